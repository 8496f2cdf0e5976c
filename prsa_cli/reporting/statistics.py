"""The one statistics module of tables, claims and the safety table: a hierarchical bootstrap.

A configuration's metric is held per task (:class:`Sample`): ``values[env][seed, task]``, one
value per fixed evaluation task (a task evaluated several times counts once: its episodes are
averaged, so a deterministic policy's three identical repeats are one task). The point estimate
is the mean over seeds of the mean over envs of the mean over tasks.

The interval is a percentile bootstrap in two stages:

1. seeds are drawn with replacement; a deterministic configuration (every seed's per-task
   values identical, as for the planners) is one seed, and only its tasks are resampled;
2. tasks are drawn with replacement, per env, once per resample: every seed ran the same
   fixed task list, so a task's difficulty is shared by the seeds (a crossed design), and in
   a difference of two configurations the same draw serves both sides (paired by task).

A percentile interval of a mean of values in [0, 100] lies in [0, 100]: it never leaves the
metric's range. It is a point only when no resample differs from another (then
:attr:`Estimate.constant` says so). The generator is seeded, so tables are reproducible byte
for byte. With 3 seeds the seed stage has only 10 distinct draws: the interval covers the
spread of the seeds, not more; the coverage test (tests/experiments/test_statistics.py) measures
it on synthetic experiments. The IQM (Agarwal et al., NeurIPS 2021) is reported only from
:data:`IQM_MIN_SEEDS` seeds on. Holm's step-down correction (Holm 1979) adjusts the comparisons
of one claim.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IQM_MIN_SEEDS = 5  # fewer seeds: the IQM of 3 values is the median, no robust mean
RESAMPLES = 2000
CI = 0.95


def iqm(values: FloatArray) -> float:
    """Interquartile mean: drop ``int(0.25 n)`` scores at each end, average the rest."""
    flat = np.sort(np.asarray(values, dtype=np.float64).ravel())
    flat = flat[np.isfinite(flat)]
    if flat.size == 0:
        return float("nan")
    cut = int(0.25 * flat.size)
    return float(flat[cut : flat.size - cut].mean())


@dataclass(frozen=True)
class Sample:
    """Per-task values of one configuration: ``values[env]`` has shape ``(seeds, tasks)``.

    Non-finite entries (a task the seed did not run, MND of a failed task) are left out of the
    means. ``values`` may hold one row for several identical seeds; ``deterministic``: the
    method's seeds are identical copies (labelled "det.").
    """

    values: tuple[FloatArray, ...]
    seeds: tuple[int, ...]
    deterministic: bool = False

    @property
    def n_tasks(self) -> int:
        return sum(v.shape[1] for v in self.values)


def make_sample(
    values: Sequence[FloatArray], seeds: Sequence[int], deterministic: bool | None = None
) -> Sample:
    """A :class:`Sample`. Seeds whose per-task values are all identical are kept as one row (a
    resample of identical rows is that row); ``deterministic`` says whether the method is
    (default: whether the rows were identical), which only changes the label."""
    arrays = tuple(np.atleast_2d(np.asarray(v, dtype=np.float64)) for v in values)
    identical = len(seeds) > 1 and all(
        np.array_equal(v, np.broadcast_to(v[:1], v.shape), equal_nan=True) for v in arrays
    )
    if identical:
        arrays = tuple(v[:1] for v in arrays)
    return Sample(arrays, tuple(seeds), identical if deterministic is None else deterministic)


def point(sample: Sample) -> float:
    """Mean over seeds of the mean over envs of the mean over (finite) tasks."""
    per_env = [_nanmean(v, axis=1) for v in sample.values]  # (seeds,) each
    return float(_nanmean(_nanmean(np.stack(per_env), axis=0), axis=0)) if per_env else float("nan")


def per_seed(sample: Sample) -> tuple[float, ...]:
    """Each row's mean over envs of its task mean (one row for a deterministic configuration)."""
    rows = _nanmean(np.stack([_nanmean(v, axis=1) for v in sample.values]), axis=0)
    return tuple(float(x) for x in np.atleast_1d(rows))


def _nanmean(x: FloatArray, axis: int) -> FloatArray:
    finite = np.isfinite(x)
    count = finite.sum(axis=axis)
    total = np.where(finite, x, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def task_draws(sample: Sample, rng: np.random.Generator, resamples: int) -> tuple[NDArray[np.intp], ...]:
    """One task draw per env and resample, shape ``(resamples, tasks)``: shared by the seeds."""
    return tuple(rng.integers(0, v.shape[1], size=(resamples, v.shape[1])) for v in sample.values)


def resampled_means(
    sample: Sample, tasks: Sequence[NDArray[np.intp]], rng: np.random.Generator
) -> FloatArray:
    """The point estimate on each resample (shape ``(resamples,)``): seeds drawn here, tasks given."""
    resamples = tasks[0].shape[0]
    rows = sample.values[0].shape[0]
    seed_idx = rng.integers(0, rows, size=(resamples, rows))
    per_env = []
    for v, t in zip(sample.values, tasks, strict=True):
        drawn = v[seed_idx[:, :, None], t[:, None, :]]  # (resamples, seeds, tasks)
        per_env.append(_nanmean(drawn, axis=2))
    return _nanmean(_nanmean(np.stack(per_env), axis=0), axis=1)


@dataclass(frozen=True)
class Estimate:
    """A mean (one side) or a difference ``a − b`` (two sides) with its percentile interval."""

    value: float
    low: float
    high: float
    level: float  # the interval's coverage, e.g. 0.95 (less than 0.95 after Holm: 1 − α/k)
    seeds: tuple[int, ...]  # per side: the seeds behind it
    tasks: tuple[int, ...]  # per side: tasks per seed, all envs together
    deterministic: tuple[bool, ...] = ()
    constant: bool = False  # no resample differed: the interval is a point for that reason

    def text(self, digits: int) -> str:
        """``mean [low, high]`` (a difference with its sign)."""
        if not np.isfinite(self.value):
            return "n/a"
        value = f"{self.value:+.{digits}f}" if len(self.seeds) == 2 else f"{self.value:.{digits}f}"
        if not np.isfinite(self.low):
            return f"{value} [n/a]"
        note = "*" if self.constant else ""  # the tables' footnotes: "*: no resample varies"
        return f"{value} [{self.low:.{digits}f}, {self.high:.{digits}f}]{note}"

    def size(self) -> str:
        """The data behind it: ``3 × 100`` (seeds × tasks), ``det. 1 × 100`` for a deterministic side."""
        sides = [
            f"{'det. ' if det else ''}{s} × {t}"
            for s, t, det in zip(self.seeds, self.tasks, self.deterministic or (False,) * 2, strict=False)
        ]
        return " vs ".join(sides)


def interval(stats: FloatArray, level: float) -> tuple[float, float]:
    """Percentile interval of the resampled statistics (non-finite resamples left out)."""
    finite = stats[np.isfinite(stats)]
    if finite.size == 0:
        return float("nan"), float("nan")
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(finite, [alpha, 1.0 - alpha])
    return float(low), float(high)


def _size(sample: Sample) -> tuple[int, int, bool]:
    rows = 1 if sample.deterministic else len(sample.seeds)
    return rows, sample.n_tasks, sample.deterministic


def estimate_mean(
    sample: Sample, *, level: float = CI, resamples: int = RESAMPLES, seed: int = 0
) -> Estimate:
    """Mean of ``sample`` with its hierarchical-bootstrap percentile interval."""
    rows, n_tasks, det = _size(sample)
    value = point(sample)
    if n_tasks == 0 or not np.isfinite(value):
        return Estimate(float("nan"), float("nan"), float("nan"), level, (rows,), (n_tasks,), (det,))
    rng = np.random.default_rng(seed)
    stats = resampled_means(sample, task_draws(sample, rng, resamples), rng)
    low, high = interval(stats, level)
    constant = bool(np.ptp(stats[np.isfinite(stats)]) == 0)
    return Estimate(value, low, high, level, (rows,), (n_tasks,), (det,), constant)


@dataclass(frozen=True)
class Resampled:
    """Both sides of a comparison on the same resamples (the task draws shared)."""

    a: FloatArray
    b: FloatArray
    a_value: float
    b_value: float


def resample_pair(
    a: Sample, b: Sample, *, resamples: int = RESAMPLES, seed: int = 0, paired: bool = True
) -> Resampled:
    """``a`` and ``b`` resampled together: with ``paired`` and task lists of the same shape (the
    fixed task lists), one task draw serves both; else each side has its own."""
    rng = np.random.default_rng(seed)
    tasks_a = task_draws(a, rng, resamples)
    paired = paired and [v.shape[1] for v in a.values] == [v.shape[1] for v in b.values]
    tasks_b = tasks_a if paired else task_draws(b, rng, resamples)
    return Resampled(resampled_means(a, tasks_a, rng), resampled_means(b, tasks_b, rng), point(a), point(b))


def estimate_difference(a: Sample, b: Sample, pair: Resampled, *, level: float = CI) -> Estimate:
    """``mean(a) − mean(b)`` with the percentile interval of the paired resamples."""
    (ra, ta, da), (rb, tb, db) = _size(a), _size(b)
    stats = pair.a - pair.b
    low, high = interval(stats, level)
    constant = bool(np.ptp(stats[np.isfinite(stats)]) == 0) if np.isfinite(stats).any() else False
    return Estimate(pair.a_value - pair.b_value, low, high, level, (ra, rb), (ta, tb), (da, db), constant)


def relative_stats(pair: Resampled, *, lower_is_better: bool) -> FloatArray:
    """The resampled gain of ``a`` over ``b`` relative to ``b``, in %: (a − b)/b, or (b − a)/b when
    lower is better."""
    sign = -1.0 if lower_is_better else 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(sign * (pair.a - pair.b) / pair.b * 100.0, dtype=np.float64)


def bootstrap_p(stats: FloatArray, null: float = 0.0) -> float:
    """Two-sided bootstrap p-value of ``null``: twice the smaller tail, at most 1 (the percentile
    interval of level 1 − p has ``null`` at its edge)."""
    finite = stats[np.isfinite(stats)]
    if finite.size == 0:
        return 1.0
    tail = min(float(np.mean(finite <= null)), float(np.mean(finite >= null)))
    return min(1.0, 2.0 * tail)


def holm(p_values: Sequence[float], alpha: float = 1.0 - CI) -> tuple[list[float], list[float]]:
    """Holm's step-down: the adjusted p-values, and each comparison's interval level.

    The comparison with the i-th smallest p-value (i = 1 … m) is tested at α/(m − i + 1);
    its adjusted p-value is max over j ≤ i of (m − j + 1)·p_(j), capped at 1, and its interval
    is drawn at level 1 − α/(m − i + 1).
    """
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    adjusted, levels = [1.0] * m, [1.0 - alpha] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        adjusted[i] = running
        levels[i] = 1.0 - alpha / (m - rank)
    return adjusted, levels


@dataclass(frozen=True)
class Summary:
    """A table cell: the mean with its interval, the per-seed values, and the IQM from 5 seeds on."""

    per_seed: tuple[float, ...]  # one value for a deterministic configuration
    estimate: Estimate
    iqm: float  # NaN below IQM_MIN_SEEDS seeds

    @property
    def mean(self) -> float:
        return self.estimate.value

    @property
    def ci_low(self) -> float:
        return self.estimate.low

    @property
    def ci_high(self) -> float:
        return self.estimate.high

    @property
    def n(self) -> int:
        return len(self.per_seed)


def summarize(sample: Sample, *, resamples: int = RESAMPLES, level: float = CI, seed: int = 0) -> Summary:
    """The cell of ``sample``: :func:`estimate_mean`, per-seed values, and the IQM of the per-seed
    values where there are at least :data:`IQM_MIN_SEEDS` (independent) seeds."""
    seeds = per_seed(sample) if sample.values else ()
    robust = iqm(np.asarray(seeds)) if len(seeds) >= IQM_MIN_SEEDS else float("nan")
    return Summary(seeds, estimate_mean(sample, level=level, resamples=resamples, seed=seed), robust)
