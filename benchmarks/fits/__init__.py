"""Benchmarks of the topic "fits" (benchmarks/README.md)."""
