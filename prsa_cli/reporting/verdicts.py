"""A claim's comparisons and the one verdict rule (``prsa claims``).

A comparison is ``a`` against ``b`` (another configuration) or against a threshold, on one
metric, with the interval of :mod:`.statistics` (hierarchical bootstrap, paired by task). The
comparisons of one claim are corrected together with Holm's step-down: the comparison with
the i-th smallest bootstrap p-value of m gets the interval of level 1 − 0.05/(m − i + 1).
Where the paper gives a size ("about 44 %"), the gain of ``a`` over ``b`` in the claimed
direction (percentage points for a rate, or relative to ``b`` where the paper says so) gets
its interval on the same resamples and at the same level.

The verdict, one rule for every claim:

* **pending**: some runs are missing (the comparisons that can be made are shown);
* **refuted**: some comparison's interval lies wholly on the wrong side of 0 (of the
  threshold), or the paper's size lies above the interval of the measured gain;
* **reproduced**: every comparison's interval lies wholly on the claimed side and every
  paper's size lies inside or below the interval of the measured gain;
* **inconclusive**: otherwise (an interval that holds 0 and nothing against the claim).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from prsa_cli.reporting import statistics as st

Verdict = Literal["reproduced", "refuted", "inconclusive", "pending"]
Better = Literal["higher", "lower"]
Side = Literal["claimed", "wrong", "unclear", "missing"]


@dataclass(frozen=True)
class Comparison:
    """``a`` against ``b`` (a configuration) or against ``threshold``, on ``metric`` over ``envs``.

    ``size``: the paper's size of the gain of ``a`` in the claimed direction, in the metric's
    display units (percentage points for a rate) or, with ``relative``, in % of ``b``.
    """

    metric: str
    envs: tuple[str, ...]
    a: str
    b: str | None = None
    threshold: float | None = None
    better: Better = "higher"
    size: float | None = None
    relative: bool = False

    def describe(self) -> str:
        other = self.b if self.b is not None else f"{self.threshold:g}"
        sign = ">" if self.better == "higher" else "<"
        return f"{self.metric}({self.a}) {sign} {self.metric}({other}) on {', '.join(self.envs)}"


@dataclass
class Outcome:
    """A comparison measured: the sides' means, the difference (a − b, or a − threshold) at its
    Holm level, the measured gain where the paper gives a size, and the bootstrap p-value."""

    comparison: Comparison
    a_mean: st.Estimate | None
    b_mean: st.Estimate | None
    estimate: st.Estimate | None
    p_value: float = 1.0
    gain: st.Estimate | None = None
    missing: list[str] = field(default_factory=list)
    stats: np.ndarray | None = None  # the resampled differences (for the Holm level)
    gains: np.ndarray | None = None

    @property
    def side(self) -> Side:
        """Where the interval lies: wholly on the claimed side, wholly on the wrong one, or across 0."""
        e = self.estimate
        if self.missing or e is None or not math.isfinite(e.low):
            return "missing" if self.missing else "unclear"
        if e.low > 0.0 or e.high < 0.0:
            above = e.low > 0.0
            return "claimed" if above == (self.comparison.better == "higher") else "wrong"
        return "unclear"

    @property
    def size_above(self) -> bool:
        """The paper's size lies above the interval of the measured gain."""
        c, g = self.comparison, self.gain
        return c.size is not None and g is not None and math.isfinite(g.high) and c.size > g.high

    @property
    def size_reached(self) -> bool:
        """The paper's size (if any) lies inside or below the interval of the measured gain."""
        c, g = self.comparison, self.gain
        if c.size is None:
            return True
        return g is not None and math.isfinite(g.high) and c.size <= g.high


SampleOf = Callable[[str, Comparison], st.Sample]


def compare(sample_of: SampleOf, c: Comparison, *, resamples: int = st.RESAMPLES, seed: int = 0) -> Outcome:
    """One comparison at 95 %; :func:`apply_holm` then sets the levels of a claim's comparisons."""
    a = sample_of(c.a, c)
    missing = [] if a.seeds else [c.a]
    b = sample_of(c.b, c) if c.b is not None else None
    if b is not None and not b.seeds:
        missing.append(str(c.b))
    if missing:
        return Outcome(c, None, None, None, missing=missing)
    a_mean = st.estimate_mean(a, resamples=resamples, seed=seed)
    if b is None:  # against a threshold: the mean's resamples, shifted
        rng = np.random.default_rng(seed)
        stats = st.resampled_means(a, st.task_draws(a, rng, resamples), rng) - float(c.threshold or 0.0)
        shifted = st.Estimate(
            a_mean.value - float(c.threshold or 0.0),
            *st.interval(stats, st.CI),
            st.CI,
            a_mean.seeds,
            a_mean.tasks,
            a_mean.deterministic,
            a_mean.constant,
        )
        return Outcome(c, a_mean, None, shifted, st.bootstrap_p(stats), stats=stats)
    pair = st.resample_pair(a, b, resamples=resamples, seed=seed, paired=not c.metric.startswith("train/"))
    diff = st.estimate_difference(a, b, pair)
    gains: np.ndarray | None = None
    if c.size is not None and c.relative:
        gains = st.relative_stats(pair, lower_is_better=c.better == "lower")
    elif c.size is not None:
        gains = (pair.a - pair.b) * (-1.0 if c.better == "lower" else 1.0)
    out = Outcome(
        c,
        a_mean,
        st.estimate_mean(b, resamples=resamples, seed=seed),
        diff,
        st.bootstrap_p(pair.a - pair.b),
        stats=pair.a - pair.b,
        gains=gains,
    )
    if gains is not None:
        out.gain = _gain(out, gains, st.CI)
    return out


def _gain(o: Outcome, gains: np.ndarray, level: float) -> st.Estimate:
    c, a, b = o.comparison, o.a_mean, o.b_mean
    assert a is not None and b is not None
    sign = -1.0 if c.better == "lower" else 1.0
    value = sign * (a.value - b.value) / (b.value if c.relative else 1.0) * (100.0 if c.relative else 1.0)
    return st.Estimate(float(value), *st.interval(gains, level), level, (0,), (0,))


def apply_holm(outcomes: Sequence[Outcome]) -> None:
    """Redraw each measured comparison's interval (and gain) at its Holm level."""
    measured = [o for o in outcomes if o.stats is not None and o.estimate is not None]
    _, levels = st.holm([o.p_value for o in measured])
    for o, level in zip(measured, levels, strict=True):
        e = o.estimate
        assert e is not None and o.stats is not None
        low, high = st.interval(o.stats, level)
        o.estimate = st.Estimate(e.value, low, high, level, e.seeds, e.tasks, e.deterministic, e.constant)
        if o.gains is not None:
            o.gain = _gain(o, o.gains, level)


def verdict_of(outcomes: Sequence[Outcome]) -> Verdict:
    """The rule of the module docstring."""
    if not outcomes or any(o.missing for o in outcomes):
        return "pending"
    if any(o.side == "wrong" or o.size_above for o in outcomes):
        return "refuted"
    if all(o.side == "claimed" and o.size_reached for o in outcomes):
        return "reproduced"
    return "inconclusive"


def signed(value: float, digits: int) -> str:
    """``value`` with its sign and ``digits`` decimals, or with more where those would keep fewer
    than 2 significant digits of a non-zero value (−0.053 is "−0.053", not "−0.1")."""
    if not math.isfinite(value):
        return "n/a"
    if value != 0.0 and abs(value) < 10.0 ** (1 - digits):
        digits = 1 - math.floor(math.log10(abs(value)))
    return f"{value:+.{digits}f}"
