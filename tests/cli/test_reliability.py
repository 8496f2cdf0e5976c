"""Reliability of training runs: SIGTERM, SIGKILL + stale + resume, bad checkpoints, two at once.

These start ``prsa train`` as real subprocesses (signals cannot be tested in-process).
The specs make no gradient update (``learning_starts`` = the budget), so the env runs
at thousands of steps per second and each test takes seconds.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from tests.cli.conftest import fast_spec, subprocess_env

PRSA = [sys.executable, "-m", "prsa_cli.cli.app"]


def _client(runs: Path):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=f"sqlite:///{runs / 'mlflow.db'}")


def _start(runs: Path, spec: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*PRSA, "train", str(spec), *extra],
        env=subprocess_env(runs),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _wait_for_checkpoint(runs: Path, proc: subprocess.Popen[str], timeout: float = 180.0) -> Path:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = sorted((runs / "local").glob("*/checkpoints/ckpt_*.pt"))
        if found:
            return found[0]
        if proc.poll() is not None:
            raise AssertionError(f"training ended before its first checkpoint:\n{proc.stdout.read()}")  # type: ignore[union-attr]
        time.sleep(0.1)
    proc.kill()
    raise AssertionError("no checkpoint appeared")


def _only_train_run(runs: Path):
    client = _client(runs)
    exp = client.get_experiment_by_name("fast")
    (run,) = client.search_runs([exp.experiment_id], "tags.`prsa.run_type` = 'train'")
    return run


@pytest.mark.slow
def test_sigterm_checkpoints_and_marks_killed(seeded_store: Path, tmp_path: Path) -> None:
    spec = fast_spec(tmp_path, steps=500_000, checkpoint_every=500)
    proc = _start(seeded_store, spec)
    _wait_for_checkpoint(seeded_store, proc)
    proc.send_signal(signal.SIGTERM)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, output
    assert "Traceback" not in output
    run = _only_train_run(seeded_store)
    assert run.info.status == "KILLED"
    assert run.data.tags["prsa.stopped_by"] == "SIGTERM"
    step = int(run.data.tags["prsa.step"])
    assert 0 < step < 500_000
    folder = seeded_store / "local" / run.info.run_id / "checkpoints"
    newest = sorted(folder.glob("ckpt_*.pt"))[-1]
    assert int(newest.stem.split("_")[1]) == step  # the checkpoint written on the signal
    rows = json.loads(CliRunner().invoke(app, ["runs", "--json"]).output)
    assert rows[0]["status"] == "KILLED"

    # a truncated newest checkpoint, then no checkpoint at all: clear errors, exit 1, run left KILLED
    data = newest.read_bytes()
    newest.write_bytes(data[: len(data) // 2])
    result = CliRunner().invoke(app, ["resume", "--run", run.info.run_id])
    assert result.exit_code == 1 and "truncated or corrupt" in result.output, result.output
    assert _client(seeded_store).get_run(run.info.run_id).info.status == "KILLED"
    for path in folder.iterdir():
        path.unlink()
    result = CliRunner().invoke(app, ["resume", "--run", run.info.run_id])
    assert result.exit_code == 1 and "has no checkpoint" in result.output, result.output
    assert "Traceback" not in result.output


@pytest.mark.slow
def test_sigkill_leaves_a_stale_run_that_resumes(seeded_store: Path, tmp_path: Path) -> None:
    total = 12_000
    spec = fast_spec(tmp_path, steps=total, checkpoint_every=1_000)
    proc = _start(seeded_store, spec)
    _wait_for_checkpoint(seeded_store, proc)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    run = _only_train_run(seeded_store)
    if run.info.status == "FINISHED":  # pragma: no cover - the machine outran the kill
        pytest.skip("training finished before SIGKILL arrived")
    assert run.info.status == "RUNNING"  # nobody could mark it
    rows = json.loads(CliRunner().invoke(app, ["runs", "--json"]).output)
    assert rows[0]["status"] == "stale"
    table = CliRunner().invoke(app, ["runs"]).output
    assert "stale" in table

    result = CliRunner().invoke(app, ["resume", "--run", run.info.run_id])
    assert result.exit_code == 0, result.output
    resumed = _client(seeded_store).get_run(run.info.run_id)
    assert resumed.info.status == "FINISHED"
    assert resumed.data.tags["prsa.step"] == str(total)
    assert resumed.data.tags["prsa.resumes"] == "1"
    assert "model/final.pt" in {
        a.path for a in _client(seeded_store).list_artifacts(run.info.run_id, "model")
    }

    result = CliRunner().invoke(app, ["resume", "--run", run.info.run_id])
    assert result.exit_code == 2 and "nothing to resume" in result.output


@pytest.mark.slow
def test_two_trainings_at_once_on_a_fresh_store(store_dir: Path, tmp_path: Path) -> None:
    spec = fast_spec(tmp_path, steps=2_000, checkpoint_every=1_000)
    procs = [_start(store_dir, spec, "--seed", str(seed)) for seed in (0, 1)]
    outputs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    client = _client(store_dir)
    exp = client.get_experiment_by_name("fast")
    trains = client.search_runs([exp.experiment_id], "tags.`prsa.run_type` = 'train'")
    assert sorted(r.data.tags["prsa.seed"] for r in trains) == ["0", "1"]
    assert {r.info.status for r in trains} == {"FINISHED"}
    parents = client.search_runs([exp.experiment_id], "tags.`prsa.run_type` = 'config'")
    assert len(parents) == 1  # created once, under the store lock
    assert {r.data.tags["mlflow.parentRunId"] for r in trains} == {parents[0].info.run_id}
