"""Benchmark scripts (each prints one JSON object); importable so that workers can load them."""
