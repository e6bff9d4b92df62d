"""Benchmarks (``python -m tools.bench.NAME``); results in docs/benchmarks.md."""
