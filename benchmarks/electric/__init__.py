"""Benchmarks of the topic "electric" (benchmarks/README.md)."""
