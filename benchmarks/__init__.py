"""The benchmarks (timing and convergence studies; not run as tests), one subpackage per topic: run a script from the repository root as ``python -m benchmarks.TOPIC.NAME`` (benchmarks/README.md)."""
