"""Diagnostics and superseded variants that only past experiments and benchmarks use (not installed)."""
