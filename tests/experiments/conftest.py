"""Fixtures shared with the CLI tests (a tmpfs folder for fast SQLite stores)."""

from tests.cli.conftest import fast_tmp

__all__ = ["fast_tmp"]
