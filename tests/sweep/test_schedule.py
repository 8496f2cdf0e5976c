"""The sweep's order (no training here): list schedules worked by hand, the expected cost of a job
from the store's runs or from its spec, and the plan of several experiments in one pool."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from prsa_cli.experiments.sweep import SweepOptions, load_experiments, plan_sweep
from prsa_cli.experiments.sweep.schedule import (
    EPISODE_S,
    SETUP_S,
    STEPS_PER_S,
    History,
    dispatch_order,
    expected,
    lower_bound,
    simulate,
)
from tests.sweep.conftest import SPEC

# tiny (r1, r2: trained) + reuse (takes tiny/r1's policy, evaluated on 3 episodes) + view (tiny's
# runs under another name: the same jobs)
MULTI = (
    SPEC
    + """
[experiments.reuse]
description = "evaluates tiny's r1 policies"
extends = "tiny"
evaluation = { envs = ["train"], episodes = 3 }

[[experiments.reuse.configurations]]
name = "r1-again"
policy_from = "tiny/r1"

[experiments.view]
description = "tiny's runs again"
extends = "tiny"
mlflow_experiment = "tiny"
"""
)


# =========================================================================== list schedules
def test_longest_first_shortens_a_schedule_worked_by_hand() -> None:
    """Jobs of 1, 1, 2, 4 on 2 workers. In that order: 1 ‖ 1, then 2 ‖ 4 → ends at 5.
    Longest first (4, 2, 1, 1): 4 ‖ 2, then 1, 1 after the 2 → ends at 4 (= 8 / 2, optimal)."""
    durations = [1.0, 1.0, 2.0, 4.0]
    as_given = simulate(durations, [[], [], [], []], workers=2)
    assert (as_given.starts, as_given.ends) == ([0, 0, 1, 1], [1, 1, 3, 5])
    order = dispatch_order(list(range(4)), lambda i: durations[i], "longest")
    assert order == [3, 2, 0, 1]  # equal lengths keep the given order
    longest = simulate([durations[i] for i in order], [[], [], [], []], workers=2)
    assert (longest.starts, longest.ends) == ([0, 0, 2, 3], [4, 2, 3, 4])
    assert longest.makespan == 4 == lower_bound(durations, [[], [], [], []], workers=2)
    assert dispatch_order(list(range(4)), lambda i: durations[i], "spec") == [0, 1, 2, 3]


def test_a_job_waits_for_its_policy_source_and_a_free_worker_takes_the_next_ready_one() -> None:
    """Job 1 (1 s) takes job 0's policy (3 s); job 2 (1 s) waits for nothing. On 2 workers: 0 and 2
    start at 0; the worker freed at 1 finds job 1 still waiting; job 1 starts when job 0 ends."""
    got = simulate([3.0, 1.0, 1.0], [[], [0], []], workers=2)
    assert (got.starts, got.ends) == ([0, 3, 0], [3, 4, 1])
    assert lower_bound([3.0, 1.0, 1.0], [[], [0], []], workers=2) == 4  # the chain 0 → 1
    with pytest.raises(ValueError, match="never run"):
        simulate([1.0], [[5]], workers=1)


# =========================================================================== expected cost
def test_expected_cost_is_the_median_of_the_stores_runs_else_the_specs_estimate(tmp_path: Path) -> None:
    (spec,) = load_experiments(_write(tmp_path, SPEC), ["tiny"])
    config = spec.configurations[0]  # sac, 300 steps; evaluation: 2 episodes of `train`, T_max 50
    train_s = 300 / STEPS_PER_S["sac"]
    eval_s = 2 * EPISODE_S["learned"] * 50 / 500
    fresh = expected(config, None, train_left=1.0, evaluate=True)
    assert fresh.source == "spec"
    assert (fresh.train_s, fresh.eval_s) == pytest.approx((train_s, eval_s))
    # the median: a run resumed hours later (its wall time spans the gap) does not move it
    history = History(train_s=[100.0, 30_000.0, 120.0], eval_s=[7.0])
    known = expected(config, history, train_left=1.0, evaluate=True)
    assert (known.train_s, known.eval_s, known.source) == (120.0, 7.0, "store")
    half = expected(config, History(train_s=[100.0]), train_left=0.5, evaluate=True)
    assert half.source == "spec+store"
    assert (half.train_s, half.eval_s) == pytest.approx((50.0, eval_s))
    only_eval = expected(config, history, train_left=0.0, evaluate=True)
    assert (only_eval.seconds, only_eval.source) == (7.0, "store")
    assert expected(config, history, train_left=0.0, evaluate=False).source == "none"


def test_a_reused_policy_costs_its_records_and_its_evaluation(tmp_path: Path) -> None:
    reuse = load_experiments(_write(tmp_path, MULTI), ["reuse"])[0].configurations[0]
    got = expected(reuse, None, train_left=1.0, evaluate=True)
    assert got.train_s == SETUP_S  # not trained: tiny/r1's policy is copied
    assert got.eval_s == pytest.approx(3 * EPISODE_S["learned"] * 50 / 500)


# =========================================================================== several experiments
def test_one_pool_plans_each_run_once_and_a_reused_policy_waits_for_its_seed(tmp_path: Path) -> None:
    specs = load_experiments(_write(tmp_path, MULTI), ["reuse", "tiny", "view"])
    states = plan_sweep(None, specs, SweepOptions())
    names = [s.job.name for s in states]
    assert names == [
        "reuse/r1-again s0",
        "reuse/r1-again s1",
        "tiny/r1 s0",
        "tiny/r1 s1",
        "tiny/r2 s0",
        "tiny/r2 s1",
    ]
    by_hash = {s.job.spec_hash: s.job.name for s in states}
    waits = {s.job.name: [by_hash[h] for h in s.waits_for] for s in states}
    assert waits["reuse/r1-again s0"] == ["tiny/r1 s0"]
    assert waits["reuse/r1-again s1"] == ["tiny/r1 s1"]
    assert not any(waits[n] for n in names[2:])
    # view's 4 jobs are tiny's (same MLflow experiment, same spec hash): planned once, as tiny's
    assert {s.experiment for s in states} == {"reuse", "tiny"}
    assert len({s.job.spec_hash for s in states}) == len(states)
    # longest first: the reused jobs (5 s of records) before the 300-step trainings (3.5 s), but
    # a free worker skips a job whose source has not finished
    queue = dispatch_order(states, lambda s: s.expected.seconds, "longest")
    assert [s.job.name for s in queue] == names
    index = {s.job.spec_hash: i for i, s in enumerate(queue)}
    got = simulate([s.expected.seconds for s in queue], [[index[h] for h in s.waits_for] for s in queue], 2)
    assert got.starts[2] == got.starts[3] == 0.0  # tiny/r1 s0 and s1 start first
    assert got.starts[0] == got.ends[2] == pytest.approx(300 / STEPS_PER_S["sac"])  # then its reuse
    assert got.starts[1] == got.ends[3]


def test_config_filter_keeps_the_named_configurations_of_each_experiment(tmp_path: Path) -> None:
    path = _write(tmp_path, MULTI)
    specs = load_experiments(path, ["tiny", "reuse"], configurations=["r2", "r1-again"])
    assert [(s.name, [c.name for c in s.configurations]) for s in specs] == [
        ("tiny", ["r2"]),
        ("reuse", ["r1-again"]),
    ]
    everything = load_experiments(path, None, every=True)
    assert [s.name for s in everything] == ["tiny", "reuse", "view"]


# =========================================================================== the CLI
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--exp", "tiny", "--exp", "nope"], "no experiment named 'nope'"),
        (["--all", "--exp", "tiny"], "give --all or --exp, not both"),
        (
            ["--exp", "tiny", "--exp", "reuse", "-c", "zzz"],
            "no experiment of the sweep has a configuration named zzz",
        ),
        (["--all", "--set", "training.total_steps=0"], "total_steps"),
    ],
)
def test_every_experiment_is_validated_before_anything_is_written(
    store_dir: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    result = CliRunner().invoke(app, ["sweep", str(_write(tmp_path, MULTI)), *args])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split())
    assert "Traceback" not in result.output
    assert not store_dir.exists()


def test_dry_run_prints_the_plan_and_writes_nothing(store_dir: Path, tmp_path: Path) -> None:
    args = ["sweep", str(_write(tmp_path, MULTI)), "--all", "--eval", "--dry-run", "-j", "2"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    out = " ".join(result.output.split())
    assert "plan: 6 job(s) to run (0 done already) on 2 slot(s)" in out
    assert "expected makespan" in out
    lines = [line for line in result.output.splitlines() if "reuse/r1-again s1" in line]
    assert len(lines) == 1 and "tiny/r1 s1" in lines[0]  # its wait is shown
    assert not store_dir.exists()


def _write(folder: Path, text: str) -> Path:
    path = folder / "multi.toml"
    path.write_text(text)
    return path
