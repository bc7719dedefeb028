"""Benchmarks against other soft-robot simulators (``softfmu bench --peers``)."""
