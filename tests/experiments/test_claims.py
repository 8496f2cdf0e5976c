"""``prsa claims``: the verdict rule on hand-made per-seed, per-task data (one test per outcome),
Holm's correction worked by hand, the size check, and the claims' names against experiments.toml."""

from __future__ import annotations

import pytest

from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.reporting import claims as c
from prsa_cli.reporting import verdicts as v
from prsa_cli.reporting.eval_sets import EvalSet
from prsa_cli.reporting.statistics import holm


def _record(outcome: str, task: int, risk: float = 1.0) -> EpisodeRecord:
    return EpisodeRecord(
        world="w",
        task_id=task,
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


def _sets(config: str, successes_per_seed: list[int], env: str = "S", n: int = 100) -> list[EvalSet]:
    """Per seed: the first k of n tasks succeed, the rest collide (each task run 3 times, as a
    deterministic policy's repeats: the task must still count once)."""
    return [
        EvalSet(
            config,
            config,
            0,
            seed,
            env,
            tuple(_record("success" if t < k else "collision", t) for t in range(n) for _ in range(3)),
            f"t{config}{seed}",
            f"e{config}{seed}",
        )
        for seed, k in enumerate(successes_per_seed)
    ]


def _check(comparisons: tuple[v.Comparison, ...], sets: list[EvalSet]) -> c.ClaimResult:
    claim = c.Claim("k", "s", "w", "x", comparisons)
    return c.check_claim(claim, c.sampler(sets, {}))


SR = v.Comparison("SR", ("S",), "ours", "apf")


def test_reproduced_when_every_interval_is_on_the_claimed_side() -> None:
    result = _check((SR,), _sets("ours", [90, 92, 94]) + _sets("apf", [40, 40, 40]))
    (o,) = result.outcomes
    assert o.a_mean is not None and o.a_mean.value == pytest.approx(92.0)
    assert o.b_mean is not None and o.b_mean.deterministic == (True,)  # identical seeds: one row
    assert o.estimate is not None and o.estimate.value == pytest.approx(52.0)
    assert o.side == "claimed" and result.verdict == "reproduced"


def test_refuted_when_a_comparison_lies_clearly_on_the_wrong_side() -> None:
    """The paper says ours > apf; the data say apf is far ahead in one of two comparisons."""
    ok = v.Comparison("SR", ("D1",), "ours", "apf")
    sets = _sets("ours", [90, 92, 94]) + _sets("apf", [40] * 3)
    sets += _sets("ours", [20, 25, 30], env="D1") + _sets("apf", [80] * 3, env="D1")
    result = _check((SR, ok), sets)
    assert [o.side for o in result.outcomes] == ["claimed", "wrong"]
    assert result.verdict == "refuted"  # the old rule said "mixed": one comparison pointed the claimed way


def test_refuted_when_the_papers_size_lies_above_the_interval() -> None:
    """ours beats apf by 10 points ([~2, ~18]); the paper says by 33: the size is excluded."""
    sized = v.Comparison("SR", ("S",), "ours", "apf", size=33.0)
    result = _check((sized,), _sets("ours", [50, 50, 50]) + _sets("apf", [40, 40, 40]))
    (o,) = result.outcomes
    assert o.side == "claimed" and o.gain is not None
    assert o.gain.value == pytest.approx(10.0) and 0.0 < o.gain.low < 10.0 < o.gain.high < 33.0
    assert o.size_above and result.verdict == "refuted"
    inside = _check(
        (v.Comparison("SR", ("S",), "ours", "apf", size=12.0),),
        _sets("ours", [50] * 3) + _sets("apf", [40] * 3),
    )
    assert inside.verdict == "reproduced"  # 12 lies inside the gain's interval
    relative = _check(
        (v.Comparison("SR", ("S",), "ours", "apf", size=44.0, relative=True),),
        _sets("ours", [50] * 3) + _sets("apf", [40] * 3),
    )
    gain = relative.outcomes[0].gain  # (50 − 40)/40 = 25 %, but b = 40 of 100 tasks is uncertain
    assert gain is not None and gain.value == pytest.approx(25.0) and gain.low < 25.0 < 44.0 < gain.high
    assert relative.verdict == "reproduced"


def test_inconclusive_when_an_interval_holds_zero() -> None:
    result = _check((SR,), _sets("ours", [52, 45, 48]) + _sets("apf", [50, 50, 50]))
    (o,) = result.outcomes
    assert o.estimate is not None and o.estimate.low < 0.0 < o.estimate.high
    assert o.side == "unclear" and result.verdict == "inconclusive"


def test_pending_when_runs_are_missing_and_a_threshold_comparison() -> None:
    absent = _check((SR,), _sets("ours", [90, 90, 90]))
    assert absent.outcomes[0].missing == ["apf"] and absent.verdict == "pending"
    above = v.Comparison("SR", ("S",), "ours", threshold=90.0)
    high = _check((above,), _sets("ours", [99, 100, 98]))
    assert high.outcomes[0].estimate is not None and high.outcomes[0].estimate.value == pytest.approx(9.0)
    assert high.verdict == "reproduced"
    assert _check((above,), _sets("ours", [60, 62, 58])).verdict == "refuted"


def test_holm_by_hand() -> None:
    # p = 0.01, 0.04, 0.03; m = 3: sorted 0.01 (x 3 = 0.03), 0.03 (x 2 = 0.06),
    # 0.04 (x 1 = 0.04, but the running max is 0.06)
    adjusted, levels = holm([0.01, 0.04, 0.03])
    assert adjusted == pytest.approx([0.03, 0.06, 0.06])
    assert levels == pytest.approx([1 - 0.05 / 3, 1 - 0.05 / 1, 1 - 0.05 / 2])
    assert holm([0.5]) == ([0.5], [0.95])


def test_a_claims_comparisons_are_drawn_at_their_holm_levels() -> None:
    other = v.Comparison("SR", ("D1",), "ours", "apf")
    sets = _sets("ours", [90, 92, 94]) + _sets("apf", [40] * 3)
    sets += _sets("ours", [52, 45, 48], env="D1") + _sets("apf", [50] * 3, env="D1")
    first, second = _check((SR, other), sets).outcomes
    assert first.estimate is not None and second.estimate is not None
    assert first.p_value < second.p_value
    assert first.estimate.level == pytest.approx(1 - 0.05 / 2) and second.estimate.level == pytest.approx(
        0.95
    )
    alone = _check((SR,), sets).outcomes[0].estimate
    assert alone is not None and alone.level == 0.95
    assert alone.high - alone.low < first.estimate.high - first.estimate.low  # the corrected one is wider


def test_signed_keeps_a_small_value_visible() -> None:
    assert v.signed(-0.053, 1) == "-0.053"
    assert v.signed(-0.0531, 3) == "-0.053"
    assert v.signed(12.34, 1) == "+12.3" and v.signed(1.04, 1) == "+1.0" and v.signed(0.5, 1) == "+0.50"
    assert v.signed(0.0, 1) == "+0.0"
    assert v.signed(float("nan"), 1) == "n/a"


def test_training_claims_read_one_value_per_seed() -> None:
    up = v.Comparison("train/R_Ae", ("train",), "irsac-r1", "sac-r1")
    training = {
        ("irsac-r1", "train/R_Ae"): {0: 1.0, 1: 1.2, 2: 1.1},
        ("sac-r1", "train/R_Ae"): {0: 0.2, 1: 0.3, 2: 0.1},
    }
    result = c.check_claim(c.Claim("k", "s", "w", "x", (up,)), c.sampler([], training))
    (o,) = result.outcomes
    assert o.estimate is not None and o.estimate.value == pytest.approx(0.9)
    assert o.estimate.size() == "3 × 1 vs 3 × 1" and result.verdict == "reproduced"
    # every resample of 3 vs 3 seeds: the interval lies within the extreme differences 1.2 − 0.1 and 1.0 − 0.3
    assert o.estimate.low >= 0.7 - 1e-12 and o.estimate.high <= 1.1 + 1e-12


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
            if not comparison.metric.startswith("train/"):
                assert set(comparison.envs) <= labels, (claim.key, comparison.envs, labels)
    substitutes = {claim.key for claim in c.CLAIMS if claim.substitute}
    assert substitutes == {"real-world-beats-movebase", "real-world-best"}
    assert {"icm-training-reward", "icm-faster-learning", "r1-training-risk", "lowest-mnr"} <= {
        claim.key for claim in c.CLAIMS
    }


def test_every_paper_number_names_an_experiment_of_experiments_toml() -> None:
    """``prsa table N`` / ``prsa figure N`` resolve N through TABLE_EXPERIMENTS (Fig. 8 was missing)."""
    from pathlib import Path

    from prsa_cli.cli.figure import FIGURES
    from prsa_cli.experiments.spec import experiment_names
    from prsa_cli.reporting.tables import TABLE_EXPERIMENTS

    names = set(experiment_names(Path(__file__).resolve().parents[2] / "experiments.toml"))
    assert {str(n) for n in FIGURES if n != 2} <= set(TABLE_EXPERIMENTS)
    assert set(TABLE_EXPERIMENTS.values()) <= names


def test_markdown_marks_substitutes_and_sides() -> None:
    claim = c.Claim("real", "s", "w", "x", (SR,), substitute=c.SUBSTITUTE)
    md = c.claims_markdown(
        [c.check_claim(claim, c.sampler(_sets("ours", [90] * 3) + _sets("apf", [40] * 3), {}))]
    )
    assert "| real (substitute) | **reproduced** |" in md and "Substitute: tested on a simulated" in md
    assert "| claimed |" in md and "det. 1 × 100 vs det. 1 × 100" in md
