"""The committed reproduction travels: importing its bundles into a fresh embedded store
and running ``prsa table`` gives the committed tables byte for byte.

``docs/reproduction/reproduce.py regenerate`` wrote those tables from the same bundles;
this test is what a fresh clone does by hand (``prsa import docs/reproduction/bundles/*``).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app

REPO = Path(__file__).resolve().parents[2]
HERE = REPO / "docs" / "reproduction"
TABLE_NUMBER = {"table3": "3", "table4": "4", "fig10": "10", "fig11": "11", "robustness": "robustness"}

# one import of every bundle (6-10 min on 2 busy cores), shared by the table checks
SLOW = (pytest.mark.timeout(1800), pytest.mark.slow)


def _committed_tables() -> list[str]:
    return sorted(p.stem for p in (HERE / "tables").glob("*.md") if p.stem in TABLE_NUMBER)


def test_there_is_a_committed_reproduction_to_check() -> None:
    assert _committed_tables(), "docs/reproduction/tables holds no table: run docs/reproduction/reproduce.py"
    assert sorted((HERE / "bundles").glob("*.zip"))


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Every committed bundle imported into one fresh embedded store, as a fresh clone does: a
    table's provenance line names the training runs of the policies it reuses, which live in
    other experiments' bundles."""
    runs = tmp_path_factory.mktemp("reproduced") / "runs"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("PRSA_RUNS_DIR", str(runs))
        patch.delenv("MLFLOW_TRACKING_URI", raising=False)
        patch.chdir(REPO)  # the table layout comes from ./experiments.toml
        result = CliRunner().invoke(app, ["import", *map(str, sorted((HERE / "bundles").glob("*.zip")))])
        assert result.exit_code == 0, result.output
        yield runs


@pytest.mark.parametrize("name", _committed_tables() or ["(none)"])
@SLOW[0]
@SLOW[1]
def test_committed_bundles_regenerate_the_committed_table(
    name: str, reproduced: Path, tmp_path: Path
) -> None:
    assert name in TABLE_NUMBER, "no committed table"
    result = CliRunner().invoke(app, ["table", TABLE_NUMBER[name], "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    suffixes = ("md", "csv") if name == "robustness" else ("md", "csv", "tex")  # robustness: no LaTeX
    for suffix in suffixes:
        assert (tmp_path / f"{name}.{suffix}").read_bytes() == (
            HERE / "tables" / f"{name}.{suffix}"
        ).read_bytes()


def _reproduce_module() -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location("reproduce", HERE / "reproduce.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.timeout(120)
def test_dirty_files_lists_changes_and_untracked_files_but_not_ignored_ones(tmp_path: Path) -> None:
    import subprocess

    reproduce = _reproduce_module()
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-C", str(tmp_path)]
    subprocess.run([*git, "init", "-q"], check=True)
    (tmp_path / ".gitignore").write_text("runs/\n")
    (tmp_path / "a.txt").write_text("a\n")
    subprocess.run([*git, "add", "."], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "init"], check=True)
    assert reproduce.dirty_files(tmp_path) == []
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "mlflow.db").write_text("")  # ignored: not dirty
    assert reproduce.dirty_files(tmp_path) == []
    (tmp_path / "a.txt").write_text("changed\n")
    (tmp_path / "new.py").write_text("")
    assert sorted(reproduce.dirty_files(tmp_path)) == ["a.txt", "new.py"]


@pytest.mark.timeout(120)
def test_a_release_from_a_dirty_tree_is_refused_before_anything_is_built(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    reproduce = _reproduce_module()
    monkeypatch.setattr(reproduce, "dirty_files", lambda root=None: ["prsa_cli/x.py", "notes.md"])

    def never(staged: Path) -> None:
        raise AssertionError("built from a dirty tree")

    monkeypatch.setattr(reproduce, "build", never)
    with pytest.raises(SystemExit, match=r"refusing to make release v9 from a dirty tree \(2 file\(s\)"):
        reproduce.release("v9", dry_run=True)
