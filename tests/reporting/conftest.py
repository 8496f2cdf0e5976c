"""The tracking-store fixtures of the CLI tests, for the reports built from a real store."""

from tests.cli.conftest import fast_tmp, seeded_store, store_dir, store_template

__all__ = ["fast_tmp", "seeded_store", "store_dir", "store_template"]
