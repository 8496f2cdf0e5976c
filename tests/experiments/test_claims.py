"""``prsa claims``: the interval arithmetic by hand, the verdict rule, and a claim end to end
on synthetic evaluation records whose success rates are known."""

from __future__ import annotations

import math

import pytest

from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.reporting import claims as c
from prsa_cli.reporting.eval_sets import EvalSet


def test_mean_ci_is_the_t_interval() -> None:
    est = c.mean_ci([90.0, 92.0, 94.0])
    # mean 92, s = 2, n = 3: half width = t(0.975, 2) * 2 / sqrt(3) = 4.302653 * 1.154701
    assert est.value == pytest.approx(92.0)
    assert est.high - est.value == pytest.approx(4.302652729911275 * 2.0 / math.sqrt(3.0))
    one = c.mean_ci([50.0])
    assert one.value == 50.0 and math.isnan(one.low)


def test_difference_ci_is_welch() -> None:
    a, b = [10.0, 12.0, 14.0], [1.0, 2.0, 6.0]
    est = c.difference_ci(a, b)
    va, vb = 4.0 / 3.0, 7.0 / 3.0  # sample variances / n: 4/3 and 7/3
    se = math.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 2)
    from scipy import stats

    assert est.value == pytest.approx(9.0)
    assert est.high - est.value == pytest.approx(stats.t.ppf(0.975, dof) * se)
    assert dof == pytest.approx(242.0 / 65.0)  # (11/3)^2 / ((16/9 + 49/9) / 2)
    constant = c.difference_ci([5.0, 5.0], [3.0, 3.0, 3.0])  # planners on fixed tasks: no spread
    assert (constant.value, constant.low, constant.high) == (2.0, 2.0, 2.0)


def _record(outcome: str, risk: float = 1.0) -> EpisodeRecord:
    return EpisodeRecord(
        world="w",
        task_id=0,
        start_x=0,
        start_y=0,
        start_theta=0,
        goal_x=1,
        goal_y=1,
        outcome=outcome,
        steps=10,
        path_length=1.0,
        time=1.0,
        risk_total=risk,
        return_ex=0.0,
        score=0.0,
    )


def _sets(config: str, successes_per_seed: list[int], env: str = "S", n: int = 10) -> list[EvalSet]:
    return [
        EvalSet(
            config,
            config,
            0,
            seed,
            env,
            tuple(_record("success") for _ in range(k)) + tuple(_record("collision") for _ in range(n - k)),
            f"t{config}{seed}",
            f"e{config}{seed}",
        )
        for seed, k in enumerate(successes_per_seed)
    ]


def test_verdicts_follow_one_rule() -> None:
    clear = c.Comparison("SR", ("S",), "ours", "apf")
    sets = _sets("ours", [9, 9, 10]) + _sets("apf", [2, 3, 2])
    outcome = c.compare(sets, clear)
    assert outcome.a_mean.value == pytest.approx(93.333333) and outcome.b_mean is not None
    assert outcome.points_the_claimed_way and outcome.ci_on_the_claimed_side
    assert c.verdict_of([outcome]) == "reproduced"

    close = c.compare(_sets("ours", [6, 9, 3]) + _sets("apf", [5, 5, 6]), clear)
    assert close.points_the_claimed_way and not close.ci_on_the_claimed_side
    assert c.verdict_of([outcome, close]) == "mixed"

    wrong = c.compare(_sets("ours", [1, 2, 1]) + _sets("apf", [9, 9, 9]), clear)
    assert c.verdict_of([wrong]) == "not reproduced"
    absent = c.compare(_sets("ours", [9, 9, 9]), clear)
    assert absent.missing == ["apf"] and c.verdict_of([outcome, absent]) == "pending"

    above = c.compare(_sets("ours", [10, 10, 9]), c.Comparison("SR", ("S",), "ours", threshold=90.0))
    assert above.points_the_claimed_way and not above.ci_on_the_claimed_side  # 96.7 [82.3, 111.0]
    assert c.verdict_of([above]) == "mixed"


def test_seed_values_pool_the_claims_envs_and_skip_incomplete_seeds() -> None:
    sets = _sets("x", [10, 0], env="S") + _sets("x", [0], env="D1")
    assert c.seed_values(sets, "x", ("S", "D1"), "SR") == {0: 50.0}  # seed 1 has no D1 evaluation
    assert c.seed_values(sets, "x", ("S",), "SR") == {0: 100.0, 1: 0.0}


def test_the_claims_name_configurations_of_experiments_toml() -> None:
    from pathlib import Path

    from prsa_cli.experiments.spec import load_experiment

    spec = Path(__file__).resolve().parents[2] / "experiments.toml"
    for claim in c.CLAIMS:
        experiment = load_experiment(spec, claim.experiment, check_files=False)
        names = {config.name for config in experiment.configurations}
        labels = {s.label for config in experiment.configurations for s in config.evaluation.envs}
        for comparison in claim.comparisons:
            assert {comparison.a, comparison.b} - {None} <= names, (claim.key, comparison)
            assert set(comparison.envs) <= labels, (claim.key, comparison.envs, labels)


def test_every_paper_number_names_an_experiment_of_experiments_toml() -> None:
    """``prsa table N`` / ``prsa figure N`` resolve N through TABLE_EXPERIMENTS (Fig. 8 was missing)."""
    from pathlib import Path

    from prsa_cli.cli.figure import FIGURES
    from prsa_cli.experiments.spec import experiment_names
    from prsa_cli.reporting.tables import TABLE_EXPERIMENTS

    names = set(experiment_names(Path(__file__).resolve().parents[2] / "experiments.toml"))
    assert {str(n) for n in FIGURES if n != 2} <= set(TABLE_EXPERIMENTS)
    assert set(TABLE_EXPERIMENTS.values()) <= names
