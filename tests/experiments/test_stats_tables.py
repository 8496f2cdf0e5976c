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
from prsa_cli.reporting.statistics import bootstrap_iqm_ci, iqm, summarize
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


def test_bootstrap_ci_is_seeded_and_brackets_the_iqm() -> None:
    scores = np.array([[0.9, 0.8], [0.7, 0.6], [0.95, 0.5], [0.4, 0.85]])
    a = bootstrap_iqm_ci(scores, resamples=500, seed=1)
    b = bootstrap_iqm_ci(scores, resamples=500, seed=1)
    assert a == b
    assert a[0] <= iqm(scores) <= a[1]
    assert bootstrap_iqm_ci(np.full((3, 2), 0.5), resamples=200) == (0.5, 0.5)


def test_summarize_by_hand() -> None:
    # two envs, three seeds: per-seed value = mean over envs
    scores = np.array([[1.0, 0.0], [0.5, 0.5], [1.0, 1.0]])
    s = summarize(scores, resamples=200)
    assert s.per_seed == (0.5, 0.5, 1.0)
    assert s.mean == pytest.approx(2.0 / 3.0)
    assert s.std == pytest.approx(math.sqrt(((0.5 - 2 / 3) ** 2 * 2 + (1 / 3) ** 2) / 2))  # ddof = 1
    one = summarize(np.array([[0.25]]), resamples=100)
    assert (one.mean, one.std, one.iqm) == (0.25, 0.0, 0.25)


def _record(
    outcome: str,
    steps: int = 10,
    path: float = 2.0,
    risk: float = 1.0,
    ret: float = 5.0,
    score: float | None = None,
) -> EpisodeRecord:
    if score is None:
        score = 1.0 - path / 25.0 if outcome == "success" else -1.0
    return EpisodeRecord(
        world="w",
        task_id=0,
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
    """Config A: seed 0 SR 1/2 on e1 and 1/1 on e2; seed 1 SR 0/2 on e1 and 1/1 on e2. Config B: one seed."""
    s, c, lost = _record("success"), _record("collision", risk=110.0), _record("lost", steps=20)
    return [
        EvalSet("a", "A", 0, 0, "e1", (s, c), "t0", "v0"),
        EvalSet("a", "A", 0, 0, "e2", (s,), "t0", "v0"),
        EvalSet("a", "A", 0, 1, "e1", (c, lost), "t1", "v1"),
        EvalSet("a", "A", 0, 1, "e2", (s,), "t1", "v1"),
        EvalSet("b", "B", 1, 0, "e1", (lost,), "t2", "v2"),
    ]


def test_table_pooled_over_envs() -> None:
    table = build_table(
        _sets(), ReportSpec(metrics=["SR", "CR", "LR", "MNR"], bootstrap=200), title="t", experiment="x"
    )
    a, b = table.rows
    assert (a.configuration, a.env, a.seeds) == ("A", "all", (0, 1))
    # per seed: mean over envs of SR in %: seed 0 (50 + 100)/2 = 75, seed 1 (0 + 100)/2 = 50
    assert a.cells["SR"].per_seed == (75.0, 50.0)
    assert a.cells["SR"].mean == 62.5
    assert a.cells["SR"].std == pytest.approx(math.sqrt(2 * 12.5**2))
    # CR: seed 0 (50 + 0)/2 = 25; seed 1 (50 + 0)/2 = 25
    assert a.cells["CR"].per_seed == (25.0, 25.0)
    # MNR = mean over episodes of risk_total / steps: e1 seed 0 = (0.1 + 11)/2; e2 = 0.1
    assert a.cells["MNR"].per_seed[0] == pytest.approx(((0.1 + 11.0) / 2 + 0.1) / 2)
    assert (b.configuration, b.cells["LR"].mean, b.cells["LR"].std) == ("B", 100.0, 0.0)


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
    md = table.to_markdown()
    assert "| A | e1 | 25.0 ± 35.4" in md
    tex = table.to_latex()
    assert "\\begin{tabular}" in tex and "$25.0 \\pm 35.4$" in tex
    parsed = list(csv.DictReader(io.StringIO(table.to_csv())))
    sr_a_e1 = next(
        r for r in parsed if r["configuration"] == "A" and r["env"] == "e1" and r["metric"] == "SR"
    )
    assert float(sr_a_e1["mean"]) == 25.0 and sr_a_e1["n_seeds"] == "2"
    assert table.as_json()["rows"][0]["cells"]["SR"]["per_seed"] == [50.0, 0.0]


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
