"""Several experiments in one local pool: a reused policy waits for its source's job, the store's
wall times feed the next plan, and the order of the jobs changes no run's metrics."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from prsa_cli.experiments.sweep import OrderName, SweepOptions, load_experiments, plan_sweep, run_sweep
from tests.sweep.conftest import SPEC, assert_same_metrics, histories, open_store, train_runs
from tests.sweep.test_schedule import MULTI

pytestmark = pytest.mark.slow  # trains in spawned workers


def _runs_by_job(store: Any, experiment: str) -> dict[tuple[str, str], Any]:
    return {
        (r.data.tags["prsa.configuration"], r.data.tags["prsa.seed"]): r
        for r in train_runs(store, experiment)
    }


def test_a_reused_policy_waits_for_its_source_then_the_store_times_the_next_plan(
    store_dir: Path, tmp_path: Path
) -> None:
    """On 2 workers the reused job comes first in the queue (5 s expected against 3.5 s) but may
    start only once tiny/r1 s0 has finished; started at once, it would find no policy and fail."""
    path = tmp_path / "multi.toml"
    path.write_text(MULTI)
    specs = load_experiments(path, ["reuse", "tiny"], seeds=[0], configurations=["r1", "r1-again"])
    result = run_sweep(specs, SweepOptions(max_parallel=2))
    assert [(s.job.name, s.status) for s in result.queue] == [
        ("reuse/r1-again s0", "FINISHED"),
        ("tiny/r1 s0", "FINISHED"),
    ]
    store = open_store()
    source = _runs_by_job(store, "tiny")[("r1", "0")]
    reused = _runs_by_job(store, "reuse")[("r1-again", "0")]
    assert reused.data.tags["prsa.policy_from"] == source.info.run_id
    assert reused.info.start_time >= source.info.end_time

    # the next plan: seed 1 of the same configurations is expected to cost what seed 0's runs took
    again = load_experiments(path, ["reuse", "tiny"], seeds=[1], configurations=["r1", "r1-again"])
    planned = {s.job.name: s.expected for s in plan_sweep(store, again, SweepOptions())}
    for name, run in (("tiny/r1 s1", source), ("reuse/r1-again s1", reused)):
        wall_s = (run.info.end_time - run.info.start_time) / 1000
        assert (planned[name].train_s, planned[name].source) == (wall_s, "store")


def test_the_order_of_the_jobs_changes_no_runs_metrics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One worker runs r1 (300 steps) then r2 (400 steps) in spec order, r2 then r1 longest first:
    each job's metrics are the same bit for bit, whichever job the worker process ran before."""
    text = SPEC.replace(
        'reward = { kind = "r2" }', 'reward = { kind = "r2" }\ntraining = { total_steps = 400 }'
    )
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    got: dict[str, dict[tuple[str, str], Any]] = {}
    orders: tuple[OrderName, ...] = ("spec", "longest")
    for order in orders:
        monkeypatch.setenv("PRSA_RUNS_DIR", str(tmp_path / order / "runs"))
        monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
        (spec,) = load_experiments(path, ["tiny"], seeds=[0])
        result = run_sweep(spec, SweepOptions(max_parallel=1, order=order))
        assert [s.status for s in result.jobs] == ["FINISHED", "FINISHED"]
        got[order] = {
            name: histories(open_store(), run.info.run_id)
            for name, run in _runs_by_job(open_store(), "tiny").items()
        }
        started = sorted(_runs_by_job(open_store(), "tiny").items(), key=lambda kv: kv[1].info.start_time)
        assert [name for name, _ in started] == (
            [("r1", "0"), ("r2", "0")] if order == "spec" else [("r2", "0"), ("r1", "0")]
        )
    assert set(got["spec"]) == set(got["longest"]) == {("r1", "0"), ("r2", "0")}
    for job, metrics in got["spec"].items():
        assert_same_metrics(got["longest"][job], metrics)
