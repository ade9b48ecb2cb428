"""Benchmarks of the topic "dynamics" (benchmarks/README.md)."""
