"""Benchmarks of dobc-mj (not part of the test suite): ``python -m benchmarks [--quick]``."""
