"""Benchmarks of the topic "studies" (benchmarks/README.md)."""
