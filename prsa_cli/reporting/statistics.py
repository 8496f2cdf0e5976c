"""Aggregation over seeds: mean ± std, and the interquartile mean with a bootstrap CI.

The IQM and its stratified bootstrap follow Agarwal et al., "Deep RL at the Edge of
the Statistical Precipice" (NeurIPS 2021, the ``rliable`` library): the IQM is the
mean of the middle 50 % of the scores (``scipy.stats.trim_mean(x, 0.25)``), and
each bootstrap resample draws seeds with replacement independently for every task
(here: every evaluation env), with a seeded generator so tables are reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def iqm(values: FloatArray) -> float:
    """Interquartile mean: drop ``int(0.25 n)`` scores at each end, average the rest."""
    flat = np.sort(np.asarray(values, dtype=np.float64).ravel())
    flat = flat[np.isfinite(flat)]
    if flat.size == 0:
        return float("nan")
    cut = int(0.25 * flat.size)
    return float(flat[cut : flat.size - cut].mean())


def bootstrap_iqm_ci(
    scores: FloatArray, *, resamples: int = 2000, ci: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """Percentile CI of the IQM of ``scores`` (shape ``(n_seeds, n_tasks)``), stratified by task."""
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[:, None]
    n_seeds, n_tasks = scores.shape
    if n_seeds == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_seeds, size=(resamples, n_seeds, n_tasks))
    resampled = np.take_along_axis(np.broadcast_to(scores, (resamples, n_seeds, n_tasks)), idx, axis=1)
    stats = np.array([iqm(sample) for sample in resampled])
    stats = stats[np.isfinite(stats)]
    if stats.size == 0:
        return float("nan"), float("nan")
    alpha = (1.0 - ci) / 2.0
    low, high = np.quantile(stats, [alpha, 1.0 - alpha])
    return float(low), float(high)


@dataclass(frozen=True)
class Summary:
    """A metric over seeds. ``per_seed`` is each seed's value (averaged over the tasks)."""

    per_seed: tuple[float, ...]
    mean: float
    std: float
    iqm: float
    ci_low: float
    ci_high: float

    @property
    def n(self) -> int:
        return len(self.per_seed)


def summarize(scores: FloatArray, *, resamples: int = 2000, ci: float = 0.95, seed: int = 0) -> Summary:
    """Summarize ``scores[seed, task]``: mean ± std of the per-seed task means; IQM over all scores.

    The std is the sample standard deviation (ddof = 1) across seeds; with one seed it is 0.
    Non-finite scores (a metric undefined for a seed, e.g. MND without a success) are left out.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[:, None]
    per_seed = np.array(
        [float(np.mean(row[np.isfinite(row)])) if np.isfinite(row).any() else np.nan for row in scores]
    )
    finite = per_seed[np.isfinite(per_seed)]
    mean = float(finite.mean()) if finite.size else float("nan")
    std = float(finite.std(ddof=1)) if finite.size > 1 else (0.0 if finite.size else float("nan"))
    low, high = bootstrap_iqm_ci(scores, resamples=resamples, ci=ci, seed=seed)
    return Summary(tuple(float(x) for x in per_seed), mean, std, iqm(scores), low, high)
