"""Aggregation over seeds and the table builders, against values worked out by hand."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.experiments.spec import ReportSpec
from prsa_cli.reporting.eval_sets import EvalSet
from prsa_cli.reporting.statistics import iqm
from prsa_cli.reporting.tables import build_table


def test_iqm_by_hand() -> None:
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0])) == 2.5  # drops 1 and 4
    assert iqm(np.array([5.0, 1.0, 3.0])) == 3.0  # int(0.75) = 0 dropped: the plain mean
    # 8 scores: drop 2 at each end -> mean(3, 4, 5, 6)
    assert iqm(np.array([8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0])) == 4.5
    assert iqm(np.array([1.0, np.nan, 3.0])) == 2.0
    assert math.isnan(iqm(np.array([np.nan])))


def test_iqm_matches_scipy_trim_mean() -> None:
    import scipy.stats as scipy_stats  # the reference (an mlflow dependency)

    rng = np.random.default_rng(3)
    for n in (3, 4, 5, 9, 12, 13):
        x = rng.normal(size=n)
        assert iqm(x) == pytest.approx(scipy_stats.trim_mean(x, 0.25))


def _record(
    outcome: str,
    steps: int = 10,
    path: float = 2.0,
    risk: float = 1.0,
    ret: float = 5.0,
    score: float | None = None,
    task: int = 0,
) -> EpisodeRecord:
    if score is None:
        score = 1.0 - path / 25.0 if outcome == "success" else -1.0
    return EpisodeRecord(
        world="w",
        task_id=task,
        start_x=0.0,
        start_y=0.0,
        start_theta=0.0,
        goal_x=1.0,
        goal_y=1.0,
        outcome=outcome,
        steps=steps,
        path_length=path,
        time=steps * 0.1,
        risk_total=risk,
        return_ex=ret,
        score=score,
    )


def _sets() -> list[EvalSet]:
    """Config A: seed 0 SR 1/2 tasks on e1 and 1/1 on e2; seed 1 SR 0/2 on e1 and 1/1 on e2.
    Config B: one seed, e1 only. Each episode is a task of its own (task ids 0, 1)."""
    s, c = _record("success"), _record("collision", risk=110.0, task=1)
    c0, lost1 = _record("collision", risk=110.0), _record("lost", steps=20, task=1)
    return [
        EvalSet("a", "A", 0, 0, "e1", (s, c), "t0", "v0"),
        EvalSet("a", "A", 0, 0, "e2", (s,), "t0", "v0"),
        EvalSet("a", "A", 0, 1, "e1", (c0, lost1), "t1", "v1"),
        EvalSet("a", "A", 0, 1, "e2", (s,), "t1", "v1"),
        EvalSet("b", "B", 1, 0, "e1", (_record("lost", steps=20),), "t2", "v2"),
    ]


def test_table_pooled_over_envs() -> None:
    table = build_table(
        _sets(), ReportSpec(metrics=["SR", "CR", "LR", "MNR"], bootstrap=200), title="t", experiment="x"
    )
    (a,) = table.rows  # B's seed lacks e2: no pooled row for it
    assert (a.configuration, a.env, a.seeds) == ("A", "all", (0, 1))
    # per seed: mean over envs of SR in %: seed 0 (50 + 100)/2 = 75, seed 1 (0 + 100)/2 = 50
    assert a.cells["SR"].per_seed == (75.0, 50.0)
    assert a.cells["SR"].mean == 62.5
    # CR: seed 0 (50 + 0)/2 = 25; seed 1 (50 + 0)/2 = 25
    assert a.cells["CR"].per_seed == (25.0, 25.0)
    # MNR = mean over episodes of risk_total / steps: e1 seed 0 = (0.1 + 11)/2; e2 = 0.1
    assert a.cells["MNR"].per_seed[0] == pytest.approx(((0.1 + 11.0) / 2 + 0.1) / 2)
    # the interval of SR: 2 seeds x (2 tasks on e1, 1 on e2); its extremes are a resample of the
    # best seed on e1's success task only (100) and of the worst on its failures only (50)
    assert 50.0 <= a.cells["SR"].ci_low <= 62.5 <= a.cells["SR"].ci_high <= 100.0
    for row in table.rows:
        for cell in row.cells.values():
            assert cell.ci_low <= cell.mean <= cell.ci_high
            assert math.isnan(cell.iqm)  # fewer than 5 seeds: no IQM


def test_table_per_env_and_renderings() -> None:
    table = build_table(
        _sets(),
        ReportSpec(metrics=["SR", "MNS"], per_env=True, bootstrap=200),
        title="Table X",
        experiment="x",
    )
    rows = {(r.configuration, r.env): r for r in table.rows}
    assert set(rows) == {("A", "e1"), ("A", "e2"), ("B", "e1")}
    assert rows["A", "e1"].cells["SR"].per_seed == (50.0, 0.0)
    assert rows["A", "e2"].cells["MNS"].mean == pytest.approx(1.0 - 2.0 / 25.0)
    sr = rows["A", "e1"].cells["SR"]
    assert 0.0 <= sr.ci_low <= 25.0 <= sr.ci_high <= 100.0
    md = table.to_markdown()
    assert f"| A | e1 | 2 × 2 | 25.0 [{sr.ci_low:.1f}, {sr.ci_high:.1f}]" in md
    assert "| A | e2 | det. 1 × 1 |" in md  # both seeds' records on e2 are the same one success
    assert "0.920 [0.920, 0.920]*" in md and "*: no resample varies" in md
    tex = table.to_latex()
    assert "\\begin{tabular}" in tex and "2 $\\times$ 2" in tex
    parsed = list(csv.DictReader(io.StringIO(table.to_csv())))
    sr_a_e1 = next(
        r for r in parsed if r["configuration"] == "A" and r["env"] == "e1" and r["metric"] == "SR"
    )
    assert float(sr_a_e1["mean"]) == 25.0 and sr_a_e1["n_seeds"] == "2" and sr_a_e1["n_tasks"] == "2"
    assert table.as_json()["rows"][0]["cells"]["SR"]["per_seed"] == [50.0, 0.0]


def test_iqm_only_from_five_seeds() -> None:
    from prsa_cli.reporting.statistics import make_sample, summarize

    five = summarize(
        make_sample([np.array([[0.0], [10.0], [20.0], [30.0], [100.0]])], range(5)), resamples=50
    )
    assert five.iqm == pytest.approx(20.0)  # drops 0 and 100: mean(10, 20, 30)
    three = summarize(make_sample([np.array([[0.0], [10.0], [20.0]])], range(3)), resamples=50)
    assert math.isnan(three.iqm)


def test_rows_follow_the_spec_not_the_index_a_filtered_sweep_logged() -> None:
    from prsa_cli.reporting.eval_sets import row_position
    from prsa_cli.tracking.records import TrainRun
    from prsa_cli.tracking.tags import RunStatus

    def run(config: str, logged: int) -> TrainRun:
        tags = {"prsa.configuration": config, "prsa.config_index": str(logged)}
        return TrainRun(config, "0", RunStatus.FINISHED, 0, None, "", tags, {}, complete=True)

    # irsac-r3 was trained by `-c irsac-r3 -c sac-r3`: it logged index 0, as sac-r1 did
    runs = [run("sac-r1", 0), run("irsac-r3", 0), run("irsac-r1", 0), run("other", 1)]
    positions = {"irsac-r1": 0, "irsac-r3": 2, "sac-r1": 3}
    assert sorted(runs, key=lambda r: row_position(r, positions)) == [runs[2], runs[1], runs[0], runs[3]]
    assert row_position(runs[3], positions) == 3 + 1  # not in the spec: after every row that is
    assert [row_position(r) for r in runs] == [0, 0, 0, 1]  # no spec: the logged index
