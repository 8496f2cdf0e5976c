"""Benchmark implementations behind ``prsa bench ...`` (they measure and report, never assert)."""
