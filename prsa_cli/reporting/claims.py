"""The paper's claims, checked against the tracked runs (``prsa claims``).

Each claim is a list of comparisons between configurations of one experiment, on a
metric recomputed from the per-episode records (as ``prsa table`` does), per seed and
pooled over the envs the claim is about. A comparison is a difference of means over
seeds with a 95 % Welch t-interval (seeds are independent runs), or a mean against a
threshold with a 95 % t-interval.

The verdict follows one rule for every claim:

* **reproduced**: every comparison points the claimed way and its 95 % CI excludes
  no difference (for a threshold: the whole CI is on the claimed side);
* **not reproduced**: no comparison points the claimed way;
* **mixed**: anything in between;
* **pending**: some runs are missing (the comparisons that can be made are shown).

Magnitudes the paper quotes ("about 17 %", "about 44 %") are reported next to the
measured ones; the verdict is about the direction.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from prsa_cli.evaluation.metrics import METRICS, metric_value
from prsa_cli.reporting.eval_sets import EvalSet, collect_eval_sets

if TYPE_CHECKING:
    from prsa_cli.tracking.store import Store

Verdict = Literal["reproduced", "not reproduced", "mixed", "pending"]
CI = 0.95


@dataclass(frozen=True)
class Estimate:
    """A mean (or a difference of means) over seeds with its 95 % CI."""

    value: float
    low: float
    high: float
    n: tuple[int, ...]  # seeds behind it (one entry per side)

    def text(self, digits: int) -> str:
        if not math.isfinite(self.value):
            return "n/a"
        ci = f" [{self.low:.{digits}f}, {self.high:.{digits}f}]" if math.isfinite(self.low) else " [n/a]"
        return f"{self.value:+.{digits}f}{ci}" if len(self.n) == 2 else f"{self.value:.{digits}f}{ci}"


def mean_ci(values: Sequence[float], ci: float = CI) -> Estimate:
    """Mean of per-seed values with a t-interval (no interval from a single seed)."""
    from scipy import stats

    x = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
    if x.size == 0:
        return Estimate(math.nan, math.nan, math.nan, (0,))
    mean = float(x.mean())
    if x.size == 1:
        return Estimate(mean, math.nan, math.nan, (1,))
    half = float(stats.t.ppf(0.5 + ci / 2, x.size - 1)) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return Estimate(mean, mean - half, mean + half, (int(x.size),))


def difference_ci(a: Sequence[float], b: Sequence[float], ci: float = CI) -> Estimate:
    """mean(a) − mean(b) with a Welch t-interval (Welch–Satterthwaite degrees of freedom)."""
    from scipy import stats

    x = np.asarray([v for v in a if math.isfinite(v)], dtype=np.float64)
    y = np.asarray([v for v in b if math.isfinite(v)], dtype=np.float64)
    if x.size == 0 or y.size == 0:
        return Estimate(math.nan, math.nan, math.nan, (int(x.size), int(y.size)))
    diff = float(x.mean() - y.mean())
    if x.size < 2 or y.size < 2:
        return Estimate(diff, math.nan, math.nan, (int(x.size), int(y.size)))
    vx, vy = float(x.var(ddof=1)) / x.size, float(y.var(ddof=1)) / y.size
    se = math.sqrt(vx + vy)
    if se == 0.0:  # both sides constant over seeds (e.g. deterministic planners on fixed tasks)
        return Estimate(diff, diff, diff, (int(x.size), int(y.size)))
    dof = (vx + vy) ** 2 / ((vx**2 / (x.size - 1) if vx else 0.0) + (vy**2 / (y.size - 1) if vy else 0.0))
    half = float(stats.t.ppf(0.5 + ci / 2, dof)) * se
    return Estimate(diff, diff - half, diff + half, (int(x.size), int(y.size)))


# =========================================================================== comparisons
@dataclass(frozen=True)
class Comparison:
    """``a`` against ``b`` (a configuration) or against ``threshold``, on ``metric`` over ``envs``."""

    metric: str
    envs: tuple[str, ...]
    a: str
    b: str | None = None
    threshold: float | None = None
    better: Literal["higher", "lower"] = "higher"

    def describe(self) -> str:
        other = self.b if self.b is not None else f"{self.threshold:g}"
        sign = ">" if self.better == "higher" else "<"
        return f"{self.metric}({self.a}) {sign} {self.metric}({other}) on {', '.join(self.envs)}"


@dataclass
class Outcome:
    comparison: Comparison
    a_mean: Estimate
    b_mean: Estimate | None
    estimate: Estimate  # the difference (or the mean, against a threshold)
    missing: list[str] = field(default_factory=list)

    @property
    def points_the_claimed_way(self) -> bool:
        c, v = self.comparison, self.estimate.value
        target = 0.0 if c.b is not None else float(c.threshold or 0.0)
        return bool(v > target) if c.better == "higher" else bool(v < target)

    @property
    def ci_on_the_claimed_side(self) -> bool:
        c, e = self.comparison, self.estimate
        target = 0.0 if c.b is not None else float(c.threshold or 0.0)
        if not math.isfinite(e.low):
            return False
        return bool(e.low > target) if c.better == "higher" else bool(e.high < target)


def seed_values(
    sets: Sequence[EvalSet], configuration: str, envs: Sequence[str], metric: str
) -> dict[int, float]:
    """Per seed: ``metric`` (display units) of the records of ``envs`` pooled; only seeds with every env."""
    out: dict[int, float] = {}
    for seed in sorted({s.seed for s in sets if s.configuration == configuration}):
        mine = [s for s in sets if s.configuration == configuration and s.seed == seed and s.env in envs]
        if {s.env for s in mine} == set(envs):
            out[seed] = metric_value(metric, [r for s in mine for r in s.records])
    return out


def compare(sets: Sequence[EvalSet], c: Comparison) -> Outcome:
    a = seed_values(sets, c.a, c.envs, c.metric)
    missing = [] if a else [c.a]
    a_mean = mean_ci(list(a.values()))
    if c.b is None:
        return Outcome(c, a_mean, None, a_mean, missing)
    b = seed_values(sets, c.b, c.envs, c.metric)
    if not b:
        missing.append(c.b)
    return Outcome(
        c, a_mean, mean_ci(list(b.values())), difference_ci(list(a.values()), list(b.values())), missing
    )


# =========================================================================== the claims
@dataclass(frozen=True)
class Claim:
    key: str
    sentence: str  # the paper's words
    where: str  # where in the paper
    experiment: str  # the MLflow experiment holding the runs
    comparisons: tuple[Comparison, ...]
    magnitude: Callable[[Sequence[EvalSet]], str] | None = None  # the quoted size, measured


@dataclass
class ClaimResult:
    claim: Claim
    outcomes: list[Outcome]
    verdict: Verdict
    magnitude: str = ""

    def as_json(self) -> dict[str, Any]:
        return {
            "claim": self.claim.key,
            "sentence": self.claim.sentence,
            "experiment": self.claim.experiment,
            "verdict": self.verdict,
            "magnitude": self.magnitude,
            "comparisons": [
                {
                    "comparison": o.comparison.describe(),
                    "a": o.a_mean.value,
                    "b": o.b_mean.value if o.b_mean else o.comparison.threshold,
                    "estimate": o.estimate.value,
                    "ci": [o.estimate.low, o.estimate.high],
                    "seeds": list(o.estimate.n),
                    "claimed_way": o.points_the_claimed_way,
                    "ci_excludes_zero": o.ci_on_the_claimed_side,
                    "missing": o.missing,
                }
                for o in self.outcomes
            ],
        }


def verdict_of(outcomes: Sequence[Outcome]) -> Verdict:
    if not outcomes or any(o.missing for o in outcomes):
        return "pending"
    if all(o.ci_on_the_claimed_side for o in outcomes):
        return "reproduced"
    if not any(o.points_the_claimed_way for o in outcomes):
        return "not reproduced"
    return "mixed"


SENV_TEST = ("senv1", "senv2", "senv3")
SENV_ALL = ("senv0", "senv1", "senv2", "senv3")
DENV = ("S", "D1", "D2")
DRL = ("ours", "ipaprec-sac", "sac-sp", "itd3-cln")
PLANNERS = ("apf", "movebase")
END_TO_END = ("ipaprec-sac", "sac-sp", "itd3-cln")
REAL = ("RE1", "RE2")  # Table 5's two scenes (RE2-long goes beyond the paper)
Better = Literal["higher", "lower"]
SR_UP_LR_DOWN: tuple[tuple[str, Better], ...] = (("SR", "higher"), ("LR", "lower"))
SR_UP_CR_DOWN: tuple[tuple[str, Better], ...] = (("SR", "higher"), ("CR", "lower"))


def _relative_gain(
    experiment_metric: str, a: str, others: Sequence[str], envs: Sequence[str], lower: bool
) -> Callable[[Sequence[EvalSet]], str]:
    def measure(sets: Sequence[EvalSet]) -> str:
        mine = list(seed_values(sets, a, envs, experiment_metric).values())
        if not mine:
            return "n/a (runs missing)"
        parts = []
        for other in others:
            theirs = list(seed_values(sets, other, envs, experiment_metric).values())
            if not theirs:
                parts.append(f"{other}: n/a")
                continue
            x, y = float(np.mean(mine)), float(np.mean(theirs))
            absolute = x - y
            relative = (y - x) / y * 100.0 if lower else (x - y) / y * 100.0 if y else math.nan
            unit = " pp" if METRICS[experiment_metric].rate else ""
            parts.append(f"{other}: {absolute:+.1f}{unit} ({relative:+.0f} % relative)")
        return "; ".join(parts)

    return measure


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "prsa-generalization",
        "The proposed PRSA enhances the navigation success rate by about 17% in previously unseen "
        "environments.",
        "Conclusion; Table 4 and Fig. 9",
        "table4",
        # "traditional" are Raw and LN in the paper's own words (section 5.3); Rec is shown for context
        tuple(Comparison("SR", SENV_TEST, "prsa", other) for other in ("raw", "ln")),
        _relative_gain("SR", "prsa", ("raw", "ln", "rec"), SENV_TEST, lower=False),
    ),
    Claim(
        "over-90-narrow-dynamic",
        "Our method not only maintained a success rate exceeding 90% in challenging narrow and dynamic "
        "settings ...",
        "Conclusion; Figs. 10 and 11 (denv0 at S, D1, D2)",
        "fig10",
        tuple(Comparison("SR", (env,), "ours", threshold=90.0) for env in DENV),
    ),
    Claim(
        "mnr-44",
        "... but also reduced the mean navigation risk by approximately 44% relative to advanced "
        "end-to-end methods.",
        "Conclusion; Fig. 11",
        "fig10",
        tuple(Comparison("MNR", DENV, "ours", other, better="lower") for other in END_TO_END),
        _relative_gain("MNR", "ours", END_TO_END, DENV, lower=True),
    ),
    Claim(
        "icm-sr-lr",
        "Models incorporating intrinsic rewards demonstrate improved adaptability to novel environments and "
        "tasks, evident in higher SRs and lower LRs compared to models trained without intrinsic rewards.",
        "Section 5.2; Table 3",
        "table3",
        tuple(
            Comparison(metric, SENV_ALL, f"irsac-{r}", f"sac-{r}", better=better)
            for r in ("r1", "r2", "r3")
            for metric, better in SR_UP_LR_DOWN
        ),
    ),
    Claim(
        "r1-lowest-mnr",
        "The proposed adaptive safety optimization reward ... shows reduced navigation risk ... and "
        "smaller MNR during testing (see Table 3).",
        "Section 5.2; Table 3",
        "table3",
        tuple(
            Comparison("MNR", SENV_ALL, f"{algo}-r1", f"{algo}-{r}", better="lower")
            for algo in ("irsac", "sac")
            for r in ("r2", "r3")
        ),
    ),
    Claim(
        "drl-beats-planners",
        "Traditional planning methods like APF and MoveBase are often difficult to navigate in narrow "
        "environments, exhibiting low SR and high MNR ... DRL-based methods consistently outperform "
        "traditional planners.",
        "Section 5.4; Figs. 10 and 11",
        "fig10",
        tuple(Comparison("SR", (env,), drl, planner) for env in DENV for drl in DRL for planner in PLANNERS),
    ),
    Claim(
        "ours-best-sr-cr",
        "Our method shows the highest SR ... across all scenarios ... Compared to other navigation methods, "
        "our method maintains the lowest CR.",
        "Section 5.4; Fig. 10",
        "fig10",
        tuple(
            Comparison(metric, (env,), "ours", other, better=better)
            for env in DENV
            for metric, better in SR_UP_CR_DOWN
            for other in (*PLANNERS, *END_TO_END)
        ),
    ),
    Claim(
        "real-world-beats-movebase",
        "In real-world tasks, our method significantly outperformed the classical navigation baseline "
        "MoveBase, increasing the success rate by approximately 33%.",
        "Conclusion; Table 5 (here: the missions on two real maps, experiments.toml table5)",
        "table5",
        tuple(Comparison("SR", (env,), "prsa", "movebase") for env in REAL),
        _relative_gain("SR", "prsa", ("movebase",), REAL, lower=False),
    ),
    Claim(
        "real-world-best",
        "Our proposed method achieves superior performance, showcasing the highest success rates and "
        "navigation scores in both environments.",
        "Section 5.5; Table 5",
        "table5",
        tuple(
            Comparison(metric, (env,), "prsa", other)
            for env in REAL
            for metric in ("SR", "MNS")
            for other in ("rec", "ln", "raw", "movebase")
        ),
    ),
)


def check_claims(store: Store) -> list[ClaimResult]:
    """Every claim of :data:`CLAIMS` against the runs in ``store``."""
    cache: dict[str, list[EvalSet]] = {}
    results = []
    for claim in CLAIMS:
        if claim.experiment not in cache:
            cache[claim.experiment] = (
                collect_eval_sets(store, claim.experiment)[0] if store.experiment(claim.experiment) else []
            )
        sets = cache[claim.experiment]
        outcomes = [compare(sets, c) for c in claim.comparisons]
        magnitude = claim.magnitude(sets) if claim.magnitude else ""
        results.append(ClaimResult(claim, outcomes, verdict_of(outcomes), magnitude))
    return results


def claims_markdown(results: Sequence[ClaimResult]) -> str:
    """The claims as Markdown: sentence, comparisons with their 95 % CIs, verdict."""
    lines = [
        "# The paper's claims against the runs",
        "",
        "Generated by `prsa claims`; rule: `prsa_cli/experiments/claims.py`.",
        "",
    ]
    lines += ["| claim | verdict |", "|---|---|"]
    lines += [f"| {r.claim.key} | **{r.verdict}** |" for r in results]
    for r in results:
        lines += [
            "",
            f"## {r.claim.key}: {r.verdict}",
            "",
            f"> {r.claim.sentence}",
            "",
            f"({r.claim.where}; runs of MLflow experiment `{r.claim.experiment}`)",
            "",
        ]
        if r.magnitude:
            lines += [f"Measured size: {r.magnitude}.", ""]
        lines += [
            "| comparison | a | b | a − b [95 % CI] | claimed way | CI clear of 0 |",
            "|---|---|---|---|---|---|",
        ]
        for o in r.outcomes:
            digits = 1 if METRICS[o.comparison.metric].rate else 3
            b = o.b_mean.text(digits) if o.b_mean else f"{o.comparison.threshold:g}"
            est = o.estimate
            diff = (
                Estimate(
                    est.value - float(o.comparison.threshold or 0),
                    est.low - float(o.comparison.threshold or 0),
                    est.high - float(o.comparison.threshold or 0),
                    (*est.n, 0),
                )
                if o.b_mean is None
                else est
            )
            missing = f" (missing: {', '.join(o.missing)})" if o.missing else ""
            way, clear = (
                "yes" if flag else "no" for flag in (o.points_the_claimed_way, o.ci_on_the_claimed_side)
            )
            lines.append(
                f"| {o.comparison.describe()}{missing} | {o.a_mean.text(digits)} | {b} | {diff.text(digits)} "
                f"| {way} | {clear} |"
            )
    return "\n".join(lines) + "\n"
