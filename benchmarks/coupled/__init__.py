"""Benchmarks of the topic "coupled" (benchmarks/README.md)."""
