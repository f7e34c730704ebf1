"""Benchmarks: each script prints JSON (median, p99 and a same-run baseline)."""
