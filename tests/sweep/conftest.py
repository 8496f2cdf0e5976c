"""Fixtures of the sweep tests: a tiny 2 configurations × 2 seeds experiment, isolated stores,
and the reference metrics of one job trained uninterrupted in this process (``prsa train``).

Each job is a few hundred env steps (a few seconds); checkpoints every 100 steps, at the
episode ends (episodes of at most 50 steps), so a killed worker has one to resume from.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

SPEC = """
version = 1

[experiments.tiny]
description = "sweep test"
seeds = [0, 1]
env = { world = "train", max_episode_steps = 50 }
evaluation = { envs = ["train"], episodes = 2 }
report = { metrics = ["SR", "CR", "LR"], bootstrap = 200 }

[experiments.tiny.algorithm]
kind = "sac"
actor_hidden = [32]
critic_hidden = [32]
batch_size = 32
learning_starts = 100
buffer_size = 5000
log_every = 50

[experiments.tiny.training]
total_steps = 300
eval_every = 150
eval_envs = ["train"]
eval_episodes = 2
checkpoint_every = 100
milestones = []

[[experiments.tiny.configurations]]
name = "r1"
label = "SAC-R1"
reward = { kind = "r1" }

[[experiments.tiny.configurations]]
name = "r2"
label = "SAC-R2"
reward = { kind = "r2" }
"""

TIMING_METRICS = ("charts/SPS", "charts/steps_per_s")  # wall-clock rates: never equal


def write_spec(folder: Path) -> Path:
    path = folder / "tiny.toml"
    path.write_text(SPEC)
    return path


@pytest.fixture
def store_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """An empty, isolated runs folder (``PRSA_RUNS_DIR``); the cwd is a temporary folder too."""
    runs = tmp_path / "runs"
    monkeypatch.setenv("PRSA_RUNS_DIR", str(runs))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    yield runs


@pytest.fixture
def spec_file(tmp_path: Path) -> Path:
    return write_spec(tmp_path)


def open_store() -> Any:
    from prsa_cli.tracking.store import Store

    return Store.open(create=False)


def histories(store: Any, run_id: str) -> dict[str, dict[int, float]]:
    """Every logged metric of a run as {key: {step: value}}, timing metrics left out.

    A resumed run logs the steps between its checkpoint and the worker's death twice; the
    two values must agree (the resumed run retraces the same steps).
    """
    run = store.client.get_run(run_id)
    out: dict[str, dict[int, float]] = {}
    for key in sorted(run.data.metrics):
        if key in TIMING_METRICS:
            continue
        series: dict[int, float] = {}
        for m in store.client.get_metric_history(run_id, key):
            if m.step in series:
                same = series[m.step] == m.value or (math.isnan(series[m.step]) and math.isnan(m.value))
                assert same, f"{key} at step {m.step}: logged twice with {series[m.step]} and {m.value}"
            series[m.step] = m.value
        out[key] = series
    return out


def train_runs(store: Any, experiment: str) -> list[Any]:
    """The MLflow runs of ``experiment``'s training runs, newest first (read directly, as a peer
    of prsa's own queries)."""
    found = store.client.get_experiment_by_name(experiment)
    return list(
        store.client.search_runs(
            [found.experiment_id],
            filter_string="tags.`prsa.run_type` = 'train'",
            order_by=["attributes.start_time DESC"],
            max_results=1000,
        )
    )


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[int, float]]:
    """Metrics of job (r1, seed 0) trained by ``prsa train``'s function in this process."""
    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.experiments.training import train_experiment

    folder = tmp_path_factory.mktemp("reference")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PRSA_RUNS_DIR", str(folder / "runs"))
        mp.delenv("MLFLOW_TRACKING_URI", raising=False)
        spec = load_experiment(write_spec(folder), "tiny", seeds=[0], configurations=["r1"])
        (result,) = train_experiment(spec)
        assert result.status == "FINISHED"
        return histories(open_store(), result.run_id)


def assert_same_metrics(got: dict[str, dict[int, float]], want: dict[str, dict[int, float]]) -> None:
    """Equal metric histories, bit for bit, every point present.

    This holds for a worker killed outright too: the run's logger is flushed before each
    checkpoint file is written (``before_checkpoint``), so every point up to the checkpoint a
    retry resumes from is already stored, and the retry logs the steps after it again.
    """
    assert {"losses/qf", "eval/train/SR", "charts/episodic_return"} <= set(want)  # it trained
    assert set(got) == set(want)
    for key, series in want.items():
        assert set(got[key]) <= set(series), f"metric {key}: steps that the reference does not have"
        missing = sorted(set(series) - set(got[key]))
        assert not missing, f"metric {key}: steps {missing} were lost"
        assert got[key] == series, f"metric {key} differs"


def subprocess_env(runs: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.update({"PRSA_RUNS_DIR": str(runs), "PYTHONUNBUFFERED": "1"})
    return env
