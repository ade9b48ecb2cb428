"""Benchmarks of the topic "scale" (benchmarks/README.md)."""
