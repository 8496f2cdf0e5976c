"""Faults on the local pool: a worker killed mid-job is retried from its checkpoint, and an
interrupted sweep continues with `--resume` without training anything finished again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, cast

import pytest

from tests.sweep.conftest import (
    assert_same_metrics,
    histories,
    open_store,
    subprocess_env,
    train_runs,
    write_spec,
)

REPO = Path(__file__).resolve().parents[2]


def _first_checkpoint(runs: Path, exclude: set[str], deadline: float) -> tuple[str, Path]:
    """(run id, checkpoint file) of the first run not in ``exclude`` that has written a checkpoint."""
    while time.monotonic() < deadline:
        for ckpt in sorted((runs / "local").glob("*/checkpoints/ckpt_*.pt")):
            run_id = ckpt.parents[1].name
            if run_id not in exclude:
                return run_id, ckpt
        time.sleep(0.05)
    pytest.fail("no checkpoint appeared in time")


def env_restore_is_honoured() -> bool:
    """Whether the navigation env keeps an ``np_random`` set from a checkpoint at its next reset.

    The trainer's exact resume restores the env's generator by assigning ``np_random``; an env
    that re-seeds itself on its first reset in a new process throws that state away.
    """
    import numpy as np

    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.evaluation.episodes import make_env
    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.simulator.catalog import load_world

    config = load_experiment(write_spec(Path(tempfile.mkdtemp())), "tiny").configurations[0]
    tasks = []
    for seed in (0, 1):  # two envs of different seeds, given the same restored generator
        env = make_env(config, load_world("train"), seed=seed)
        env.unwrapped.np_random = np.random.Generator(np.random.PCG64(12345))
        env.reset()
        tasks.append(cast(MaplessNavEnv, env.unwrapped).task)
        env.close()
    return bool(tasks[0] == tasks[1])


@pytest.mark.slow
def test_every_metric_up_to_a_checkpoint_is_stored_before_its_file_exists(
    store_dir: Path, spec_file: Path, reference: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A resume retraces only the steps after its checkpoint, so the metrics before it must be
    in the store by the time the file is written; otherwise a SIGKILL just after the file lands
    loses them. The logger's timed batches are switched off here (one per 10^9 s), so only the
    flush before each checkpoint can have stored anything."""
    import functools

    from prsa_cli.agents import checkpoint as ckpt
    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.experiments.training import train_experiment
    from prsa_cli.tracking import writes
    from prsa_cli.tracking.logger import RunLogger

    monkeypatch.setattr(writes, "RunLogger", functools.partial(RunLogger, flush_s=1e9))
    stored_at: dict[int, dict[str, dict[int, float]]] = {}
    save = ckpt.save_checkpoint

    def save_and_look(directory: Any, step: int, *args: Any, **kwargs: Any) -> Path:
        stored_at[step] = histories(open_store(), Path(directory).parent.name)
        return save(directory, step, *args, **kwargs)

    monkeypatch.setattr(ckpt, "save_checkpoint", save_and_look)
    spec = load_experiment(spec_file, "tiny", seeds=[0], configurations=["r1"])
    (result,) = train_experiment(spec)
    assert result.status == "FINISHED"
    # the periodic ones, which a retry resumes from (the final evaluation follows the last one)
    periodic = {step: stored for step, stored in stored_at.items() if step < 300}
    assert len(periodic) >= 2, sorted(stored_at)
    for step, stored in periodic.items():
        for key, series in reference.items():
            want = {s: v for s, v in series.items() if s <= step}
            assert stored.get(key, {}) == want, f"checkpoint at step {step}: {key} not all stored"


@pytest.mark.slow
def test_killed_worker_is_retried_from_its_checkpoint(
    store_dir: Path, spec_file: Path, reference: Any
) -> None:
    """SIGKILL the worker after its first checkpoint: `prsa sweep` retries the job, the retry
    resumes the same run from its newest checkpoint, and the metrics equal an uninterrupted
    run's, every point present."""
    cmd = [sys.executable, "-m", "prsa_cli.cli.app", "sweep", str(spec_file), "-c", "r1", "-s", "0"]
    proc = subprocess.Popen(
        [*cmd, "--retries", "1"],
        cwd=store_dir.parent,
        env=subprocess_env(store_dir),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        run_id, ckpt = _first_checkpoint(store_dir, set(), time.monotonic() + 150)
        step = int(ckpt.stem.split("_")[1])
        pid = int(open_store().client.get_run(run_id).data.tags["prsa.pid"])
        assert pid != proc.pid  # the worker, not the driver
        os.kill(pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert "died (killed by signal 9)" in out
    store = open_store()
    (run,) = train_runs(store, "tiny")  # resumed in place: no second run
    assert run.info.run_id == run_id
    assert run.info.status == "FINISHED"
    assert run.data.tags["prsa.resumes"] == "1"
    assert run.data.tags["prsa.sweep.attempts"] == "2"
    assert "killed by signal 9" in run.data.tags["prsa.sweep.worker_died"]
    assert step < 300 and run.data.tags["prsa.step"] == "300"
    assert env_restore_is_honoured(), (
        "MaplessNavEnv.reset re-seeded from its construction seed, discarding the np_random "
        "restored from the checkpoint, so no resume can be exact"
    )
    assert_same_metrics(histories(store, run_id), reference)


@pytest.mark.slow
def test_resume_skips_finished_jobs_and_continues_unfinished_ones(store_dir: Path, spec_file: Path) -> None:
    """Seed 0 is trained first (by `prsa train`'s function); a sweep of seeds 0 and 1 skips it and
    is stopped (as by Ctrl-C) while seed 1 trains; `--resume` continues seed 1's run from its
    checkpoint and leaves seed 0 alone."""
    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.experiments.sweep import SweepOptions, run_sweep
    from prsa_cli.experiments.training import train_experiment

    # Long enough that the stop lands before seed 1 finishes on an idle machine too (the
    # driver notices the stop within its poll period, while a 300-step job can end first).
    total = 3000
    spec_file.write_text(spec_file.read_text().replace("total_steps = 300", f"total_steps = {total}"))
    (first,) = train_experiment(load_experiment(spec_file, "tiny", seeds=[0], configurations=["r1"]))
    spec = load_experiment(spec_file, "tiny", configurations=["r1"])
    stop = threading.Event()
    out: dict[str, Any] = {}
    sweep = threading.Thread(target=lambda: out.update(r=run_sweep(spec, SweepOptions(), stop=stop)))
    sweep.start()
    try:
        run_id, _ = _first_checkpoint(store_dir, {first.run_id}, time.monotonic() + 150)
    finally:
        stop.set()
        sweep.join(180)
    interrupted = out["r"]
    assert interrupted.interrupted
    assert [(s.job.seed, s.status) for s in interrupted.jobs] == [(0, "skipped"), (1, "KILLED")]
    store = open_store()
    killed = store.client.get_run(run_id)
    assert killed.info.status == "KILLED"
    stopped_at = int(killed.data.tags["prsa.step"])
    assert 0 < stopped_at < total

    resumed = run_sweep(spec, SweepOptions(resume=True))
    assert not resumed.interrupted
    assert [(s.job.seed, s.status, s.run_id) for s in resumed.jobs] == [
        (0, "skipped", first.run_id),
        (1, "FINISHED", run_id),
    ]
    runs = {r.info.run_id: r for r in train_runs(store, "tiny")}
    assert set(runs) == {first.run_id, run_id}  # nothing trained twice, no new run
    assert runs[first.run_id].info.end_time == store.client.get_run(first.run_id).info.end_time
    assert "prsa.resumes" not in runs[first.run_id].data.tags
    again = runs[run_id]
    assert again.info.status == "FINISHED" and again.data.tags["prsa.resumes"] == "1"
    assert again.data.tags["prsa.step"] == str(total)
    # continued from the checkpoint, not from step 0: no episode before the stop is logged twice
    steps = [m.step for m in store.client.get_metric_history(run_id, "charts/episodic_return")]
    assert len(steps) == len(set(steps))
    assert any(s <= stopped_at for s in steps) and max(steps) > stopped_at
