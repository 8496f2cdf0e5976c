"""The tracking layer: store location and creation, batched async logging, stale runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from prsa_cli.errors import NotFoundError
from prsa_cli.tracking import runs as run_queries
from prsa_cli.tracking import tags
from prsa_cli.tracking.logger import HEARTBEAT_TAG, RunLogger
from prsa_cli.tracking.provenance import hostname, process_start_ticks
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.store import Store, runs_dir, sqlite_path, tracking_uri
from prsa_cli.tracking.tags import RunStatus


@pytest.fixture
def runs(fast_tmp: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = fast_tmp / "runs"
    monkeypatch.setenv("PRSA_RUNS_DIR", str(folder))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    return folder


def test_default_store_is_embedded_sqlite_in_runs(runs: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert runs_dir() == runs.resolve()
    assert tracking_uri() == f"sqlite:///{runs.resolve() / 'mlflow.db'}"
    assert sqlite_path(tracking_uri()) == runs.resolve() / "mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5000")
    assert tracking_uri() == "http://127.0.0.1:5000" and sqlite_path(tracking_uri()) is None


def test_reading_a_missing_store_creates_nothing(runs: Path) -> None:
    with pytest.raises(NotFoundError, match="no runs yet"):
        Store.open(create=False)
    assert not runs.exists()


def test_experiment_artifacts_live_under_runs_and_survive_a_move(
    runs: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    store = Store.open(create=True)
    exp_id = store.ensure_experiment("demo")
    assert store.ensure_experiment("demo") == exp_id
    experiment = store.client.get_experiment(exp_id)
    assert experiment.artifact_location == str(runs.resolve() / "artifacts" / "demo")
    assert experiment.tags["prsa.artifact_location_rel"] == "artifacts/demo"
    run = store.client.create_run(exp_id)
    note = tmp_path / "note.txt"
    note.write_text("hello")
    store.client.log_artifact(run.info.run_id, str(note))
    assert (runs / "artifacts" / "demo" / run.info.run_id / "artifacts" / "note.txt").exists()
    # move the whole project's runs folder: prsa re-anchors on the relative location
    moved = tmp_path / "moved"
    shutil.move(str(runs), str(moved))
    monkeypatch.setenv("PRSA_RUNS_DIR", str(moved))
    store2 = Store.open(create=False)
    fetched = store2.fetch_artifact(store2.client.get_run(run.info.run_id), "note.txt")
    assert fetched is not None and fetched.read_text() == "hello"


class _CountingClient:
    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []
        self.metrics: list[Any] = []
        self.tags: dict[str, str] = {}

    def log_batch(self, run_id: str, metrics: Any = (), tags: Any = ()) -> None:
        self.calls.append((len(metrics), len(tags)))
        self.metrics.extend(metrics)
        self.tags.update({t.key: t.value for t in tags})


def test_logger_batches_in_the_background() -> None:
    client = _CountingClient()
    logger = RunLogger(client, "r" * 32, flush_s=60.0, heartbeat_s=0.0)  # type: ignore[arg-type]
    t0 = time.perf_counter()
    for step in range(2500):
        logger.log_metrics({"losses/q": float(step), "nan": float("nan")}, step)
    enqueue = time.perf_counter() - t0
    logger.set_tags({"prsa.step": "2499"})
    assert logger.close() == []
    assert enqueue < 1.0  # a queue put per metric, no I/O
    assert len(client.metrics) == 2500  # NaN dropped
    assert [m.step for m in client.metrics] == list(range(2500))
    assert len(client.calls) <= 4 and max(n for n, _ in client.calls) <= 1000
    assert client.tags["prsa.step"] == "2499" and HEARTBEAT_TAG in client.tags


def _fake_run(status: str, **run_tags: str) -> TrainRun:
    started = int(time.time() * 1000)
    return TrainRun(
        "r", "0", RunStatus(status), started, None, "", {"prsa.run_type": "train", **run_tags}, {}
    )


def test_stale_detection_same_host() -> None:
    me = str(os.getpid())
    alive = _fake_run(
        "RUNNING",
        **{tags.HOST: hostname(), tags.PID: me, tags.PID_START: process_start_ticks(os.getpid()) or ""},
    )
    assert run_queries.display_status(alive) == "RUNNING"
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    dead = _fake_run("RUNNING", **{tags.HOST: hostname(), tags.PID: str(proc.pid), tags.PID_START: "1"})
    assert run_queries.display_status(dead) == "stale"
    recycled = _fake_run("RUNNING", **{tags.HOST: hostname(), tags.PID: me, tags.PID_START: "12345"})
    assert run_queries.display_status(recycled) == "stale"  # the pid lives, but it is another process
    assert (
        run_queries.display_status(_fake_run("KILLED", **{tags.HOST: hostname(), tags.PID: "1"})) == "KILLED"
    )


def test_stale_detection_other_host_by_heartbeat(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(tags.STALE_AFTER_ENV, "30")
    now = time.time()
    fresh = _fake_run("RUNNING", **{tags.HOST: "elsewhere", HEARTBEAT_TAG: f"{now - 5:.3f}"})
    old = _fake_run("RUNNING", **{tags.HOST: "elsewhere", HEARTBEAT_TAG: f"{now - 300:.3f}"})
    assert run_queries.display_status(fresh, now) == "RUNNING"
    assert run_queries.display_status(old, now) == "stale"


def test_unknown_run_id_is_a_clear_error(runs: Path) -> None:
    store = Store.open(create=True)
    with pytest.raises(NotFoundError, match="no run with id 'deadbeef'"):
        run_queries.get_run(store, "deadbeef")
