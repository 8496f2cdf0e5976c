"""The hierarchical bootstrap of :mod:`prsa_cli.reporting.statistics`: its coverage on synthetic
experiments with a known mean, its range, its seeding, and the deterministic and paired cases."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from prsa_cli.reporting import statistics as st

MU = 0.8  # the known mean success probability of the synthetic experiments


def _experiment(rng: np.random.Generator, task_weight: float, seeds: int = 3, tasks: int = 100) -> np.ndarray:
    """Success (100) or failure (0) per seed and task, with E[value] = 100 MU exactly.

    p[seed, task] = w q_task + (1 − w) r_seed: a task difficulty q ~ Beta(3.2, 0.8) shared by
    the seeds (the fixed task list) and a seed effect r ~ Beta(32, 8) (std 6.2 points); both have
    mean MU, so p does.
    """
    q = rng.beta(MU * 4.0, (1 - MU) * 4.0, size=tasks)
    r = rng.beta(MU * 40.0, (1 - MU) * 40.0, size=seeds)
    p = task_weight * q[None, :] + (1.0 - task_weight) * r[:, None]
    return 100.0 * (rng.random((seeds, tasks)) < p)


def _coverage(task_weight: float, n: int = 1000) -> tuple[float, int]:
    rng = np.random.default_rng(2026)
    hits = outside = 0
    for k in range(n):
        e = st.estimate_mean(
            st.make_sample([_experiment(rng, task_weight)], range(3)), seed=k, resamples=1000
        )
        hits += e.low <= 100.0 * MU <= e.high
        outside += e.low < 0.0 or e.high > 100.0
    return hits / n, outside


@pytest.mark.slow
@pytest.mark.parametrize("task_weight", [1.0, 0.5, 0.0])
def test_coverage_of_1000_synthetic_experiments(
    task_weight: float, record_property: Callable[[str, object], None]
) -> None:
    """1,000 experiments of 3 seeds x 100 tasks: the 95 % interval holds the known mean in
    >= 93 % of them, and no interval leaves [0, 100]. Measured (seed 2026): 98.8 % with
    w = 1 (task effects only), 98.2 % with w = 0.5 (seed std 3.1 points), 94.1 % with w = 0
    (seed effects only, std 6.2 points: 3 seeds give the seed stage 10 distinct draws)."""
    coverage, outside = _coverage(task_weight)
    record_property(f"coverage_w{task_weight}", coverage)
    print(f"coverage (w = {task_weight}): {coverage:.3f}, intervals outside [0, 100]: {outside}")
    assert coverage >= 0.93 and outside == 0


def test_rate_intervals_stay_in_range_even_at_the_edges() -> None:
    rng = np.random.default_rng(0)
    for p in (0.0, 0.01, 0.5, 0.99, 1.0):
        x = np.where(rng.random((3, 100)) < p, 100.0, 0.0)
        e = st.estimate_mean(st.make_sample([x], range(3)), resamples=500)
        assert 0.0 <= e.low <= e.value <= e.high <= 100.0
    perfect = st.estimate_mean(st.make_sample([np.full((3, 100), 100.0)], range(3)), resamples=100)
    assert (perfect.low, perfect.high, perfect.constant) == (100.0, 100.0, True)
    assert perfect.text(1) == "100.0 [100.0, 100.0]*"


def test_seeded_bytes_and_the_point_estimate_by_hand() -> None:
    x = np.array([[100.0, 0.0, 100.0, 100.0], [0.0, 0.0, 100.0, 100.0]])
    sample = st.make_sample([x, np.array([[10.0], [30.0]])], [0, 1])
    assert st.point(sample) == pytest.approx(((75.0 + 10.0) / 2 + (50.0 + 30.0) / 2) / 2)  # 41.25
    assert st.per_seed(sample) == (42.5, 40.0)
    noise = np.asarray(np.random.default_rng(1).normal(50.0, 10.0, size=(3, 100)), dtype=np.float64)
    big = st.make_sample([noise], [0, 1, 2])
    a = st.estimate_mean(big, seed=3)
    assert a == st.estimate_mean(big, seed=3) and a != st.estimate_mean(big, seed=4)


def test_identical_seeds_are_one_deterministic_row() -> None:
    row = 100.0 * (np.arange(100) < 60)
    sample = st.make_sample([np.tile(row, (3, 1))], [0, 1, 2])
    assert sample.deterministic and sample.values[0].shape == (1, 100)
    e = st.estimate_mean(sample)
    assert e.size() == "det. 1 × 100"
    # tasks only: the interval is the binomial spread of 100 tasks, sqrt(60 * 40 / 100) = 4.9 points
    assert e.high - e.low == pytest.approx(2 * 1.96 * 4.9, rel=0.1)
    noisy = st.make_sample([np.tile(row, (3, 1)) + np.array([[0.0], [0.0], [1.0]])], [0, 1, 2])
    assert not noisy.deterministic


def test_pairing_by_task_narrows_a_difference() -> None:
    """b succeeds on tasks 0-59, a on tasks 0-64: paired, every resample has a ≥ b."""
    a = st.make_sample([np.tile(100.0 * (np.arange(100) < 65), (3, 1))], [0, 1, 2])
    b = st.make_sample([np.tile(100.0 * (np.arange(100) < 60), (3, 1))], [0, 1, 2])
    paired = st.estimate_difference(a, b, st.resample_pair(a, b))
    unpaired = st.estimate_difference(a, b, st.resample_pair(a, b, paired=False))
    assert paired.value == pytest.approx(5.0) == unpaired.value
    assert paired.low > 0.0 > unpaired.low
    assert st.estimate_difference(a, a, st.resample_pair(a, a)).constant  # a − a: no resample varies
    assert st.bootstrap_p(np.array([1.0, 2.0, 3.0, -1.0])) == pytest.approx(0.5)
