"""Benchmarks of the topic "mechanics" (benchmarks/README.md)."""
