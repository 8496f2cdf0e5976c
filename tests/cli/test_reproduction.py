"""The committed reproduction travels: importing its bundles into a fresh embedded store
and running ``prsa table`` gives the committed tables byte for byte.

``docs/reproduction/reproduce.py regenerate`` wrote those tables from the same bundles;
this test is what a fresh clone does by hand (``prsa import docs/reproduction/bundles/*``).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app

REPO = Path(__file__).resolve().parents[2]
HERE = REPO / "docs" / "reproduction"
TABLE_NUMBER = {"table3": "3", "table4": "4", "fig10": "10", "fig11": "11"}
RUNS_OF = {"table3": "table3", "table4": "table4", "fig10": "fig10", "fig11": "fig10"}  # bundles' experiment

pytestmark = [pytest.mark.timeout(900), pytest.mark.slow]


def _committed_tables() -> list[str]:
    return sorted(p.stem for p in (HERE / "tables").glob("*.md") if p.stem in TABLE_NUMBER)


def test_there_is_a_committed_reproduction_to_check() -> None:
    assert _committed_tables(), "docs/reproduction/tables holds no table: run docs/reproduction/reproduce.py"
    assert sorted((HERE / "bundles").glob("*.zip"))


@pytest.mark.parametrize("name", _committed_tables() or ["(none)"])
def test_committed_bundles_regenerate_the_committed_table(
    name: str, store_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert name in TABLE_NUMBER, "no committed table"
    bundles = sorted((HERE / "bundles").glob(f"{RUNS_OF[name]}-*.zip"))
    assert bundles, f"no bundles of {RUNS_OF[name]}"
    monkeypatch.chdir(REPO)  # the table layout comes from ./experiments.toml
    runner = CliRunner()
    result = runner.invoke(app, ["import", *map(str, bundles)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["table", TABLE_NUMBER[name], "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for suffix in ("md", "csv", "tex"):
        assert (tmp_path / f"{name}.{suffix}").read_bytes() == (
            HERE / "tables" / f"{name}.{suffix}"
        ).read_bytes()
