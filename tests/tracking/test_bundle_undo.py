"""A write that fails after every check passed leaves the store as it was (``bundle_undo``).

The failure is planted in MLflow's client: its artifact upload raises, after the import has
created an experiment and runs and logged their params and metrics.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from tests.tracking.conftest import (
    CONFIG_RUN,
    EVAL_RUN,
    TRAIN_RUN,
    put_run_doc,
    read_members,
    run_doc,
    run_import,
    store_state,
    write_bundle,
)


def _in_new_experiment(small_bundle: Path, out: Path) -> Path:
    members = read_members(small_bundle)
    for run_id in (CONFIG_RUN, TRAIN_RUN, EVAL_RUN):
        doc = run_doc(members, run_id)
        doc["experiment"] = "brand-new"
        put_run_doc(members, run_id, doc)
    return write_bundle(members, out)


def _fail_uploads(
    monkeypatch: pytest.MonkeyPatch, after: int, before_failing: Callable[[], None]
) -> list[str]:
    """Make the (after+1)-th artifact upload raise; returns the runs it was asked for."""
    from mlflow.tracking import MlflowClient

    real = MlflowClient.log_artifacts
    asked: list[str] = []

    def flaky(self: MlflowClient, run_id: str, local_dir: str, artifact_path: str | None = None) -> Any:
        asked.append(run_id)
        if len(asked) > after:
            before_failing()
            raise OSError(28, "No space left on device")
        return real(self, run_id, local_dir, artifact_path)

    monkeypatch.setattr(MlflowClient, "log_artifacts", flaky)
    return asked


@pytest.mark.parametrize("bundle_kind", ["same-experiment", "new-experiment"])
def test_a_failed_write_restores_the_store_byte_for_byte(
    bundle_kind: str,
    small_bundle: Path,
    fresh_store: Callable[[Path], Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    bundle = (
        small_bundle
        if bundle_kind == "same-experiment"
        else _in_new_experiment(small_bundle, tmp_path / "n.zip")
    )
    runs = fresh_store(tmp_path / "runs")
    before = store_state(runs)
    asked = _fail_uploads(monkeypatch, after=1, before_failing=lambda: None)
    code, output, exc = run_import(bundle)
    assert exc is None and code == 1, output
    text = " ".join(output.split())
    assert (
        "No space left on device" in text and "the store was restored to its state before the import" in text
    )
    assert len(asked) == 2  # one run's artifacts landed before the failure: they are gone again
    assert store_state(runs) == before


def test_a_failed_write_keeps_what_another_process_wrote_meanwhile(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    runs = fresh_store(tmp_path / "runs")
    before = store_state(runs)
    other = sqlite3.connect(runs / "mlflow.db")

    def another_process_writes() -> None:  # a training's heartbeat, say
        with other:
            other.execute("UPDATE tags SET value = 'changed meanwhile' WHERE key = 'note'")

    _fail_uploads(monkeypatch, after=1, before_failing=another_process_writes)
    code, output, _ = run_import(small_bundle)
    other.close()
    assert code == 1 and "were deleted again" in " ".join(output.split()), output
    from prsa_cli.tracking.store import Store

    client = Store.open(create=False).client
    exp = client.get_experiment_by_name("table5")
    assert exp is not None
    active = client.search_runs([exp.experiment_id])
    assert [r.data.tags["note"] for r in active] == ["changed meanwhile"]  # theirs kept, ours gone
    files = set(store_state(runs)) - set(before)
    assert files == set(), files  # the import's artifact folders are removed


def test_export_refuses_an_invalid_experiment_name(
    tmp_path: Path, fresh_store: Callable[[Path], Path]
) -> None:
    fresh_store(tmp_path / "runs")
    for name, expected in ((" ", "is empty or blank"), ("e" * 500, "500 characters long")):
        result = CliRunner().invoke(app, ["export", "--exp", name, str(tmp_path / "x.zip")])
        assert result.exit_code == 2, result.output
        assert expected in " ".join(result.output.split()) and "Traceback" not in result.output
    assert not (tmp_path / "x.zip").exists()


def test_an_interrupted_import_is_taken_back_too(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from prsa_cli.tracking.bundle_import import import_bundles

    runs = fresh_store(tmp_path / "runs")
    before = store_state(runs)

    def interrupt() -> None:
        raise KeyboardInterrupt

    _fail_uploads(monkeypatch, after=1, before_failing=interrupt)
    with pytest.raises(KeyboardInterrupt):
        import_bundles([small_bundle])
    assert store_state(runs) == before
