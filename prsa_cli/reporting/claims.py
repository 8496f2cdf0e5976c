"""The paper's claims, checked against the tracked runs (``prsa claims``).

Each claim is a list of comparisons between configurations of one experiment
(:mod:`.verdicts`: the comparisons, Holm's correction and the verdict rule). A metric of the
evaluations is recomputed per task from the per-episode records (:mod:`.samples`) and pooled
over the envs the claim is about, with the hierarchical bootstrap of :mod:`.statistics`. A
training metric (Fig. 7: ``train/R_Ae``, ``train/total_risk``) is one value per seed, the mean
over the run's training episodes (``@first-half``: over those that ended in the first half of
its env steps), so only its seeds are resampled.

A claim the paper makes of the real robot is tested here on a simulated substitute (the
missions on two real maps of ``experiments.toml`` table5): its text and ``claims.md`` say so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.evaluation.metrics import METRICS
from prsa_cli.reporting.eval_sets import EvalSet, collect_eval_sets
from prsa_cli.reporting.provenance import Provenance, provenance_of
from prsa_cli.reporting.robustness import DROP, drop_sample
from prsa_cli.reporting.samples import sample_of
from prsa_cli.reporting.statistics import Sample, make_sample
from prsa_cli.reporting.verdicts import (
    Better,
    Comparison,
    Outcome,
    SampleOf,
    Verdict,
    apply_holm,
    compare,
    signed,
    verdict_of,
)

if TYPE_CHECKING:
    from prsa_cli.tracking.records import RunRecord, TrainRun
    from prsa_cli.tracking.store import Store

SUBSTITUTE = "tested on a simulated substitute: missions on two real maps in the simulator, not the robot"


# =========================================================================== the claims
@dataclass(frozen=True)
class Claim:
    key: str
    sentence: str  # the paper's words
    where: str  # where in the paper
    experiment: str  # the MLflow experiment holding the runs
    comparisons: tuple[Comparison, ...]
    substitute: str = ""  # how a real-world claim is tested in simulation instead


@dataclass
class ClaimResult:
    claim: Claim
    outcomes: list[Outcome]
    verdict: Verdict
    provenance: Provenance | None = None  # the commits of the runs its comparisons read

    @property
    def magnitude(self) -> str:
        """The measured gains where the paper gives a size: ``vs b: gain [interval] (paper: size)``."""
        parts = []
        for o in self.outcomes:
            c = o.comparison
            if c.size is None or o.gain is None:
                continue
            unit = " %" if c.relative else " pp" if METRICS[c.metric].rate else ""
            parts.append(f"vs {c.b} on {', '.join(c.envs)}: {o.gain.text(1)}{unit} (paper: {c.size:g}{unit})")
        return "; ".join(parts)

    def as_json(self) -> dict[str, Any]:
        return {
            "claim": self.claim.key,
            "sentence": self.claim.sentence,
            "experiment": self.claim.experiment,
            "substitute": self.claim.substitute,
            "verdict": self.verdict,
            "magnitude": self.magnitude,
            "comparisons": [_outcome_json(o) for o in self.outcomes],
            "provenance": None if self.provenance is None else self.provenance.as_json(),
        }


def _outcome_json(o: Outcome) -> dict[str, Any]:
    e = o.estimate
    return {
        "comparison": o.comparison.describe(),
        "a": o.a_mean.value if o.a_mean else None,
        "b": o.b_mean.value if o.b_mean else o.comparison.threshold,
        "estimate": e.value if e else None,
        "ci": [e.low, e.high] if e else None,
        "level": e.level if e else None,
        "seeds_x_tasks": e.size() if e else None,
        "p_value": o.p_value,
        "side": o.side,
        "size": o.comparison.size,
        "gain": [o.gain.value, o.gain.low, o.gain.high] if o.gain else None,
        "missing": o.missing,
    }


SENV_TEST = ("senv1", "senv2", "senv3")
SENV_ALL = ("senv0", "senv1", "senv2", "senv3")
DENV = ("S", "D1", "D2")
DRL = ("ours", "ipaprec-sac", "sac-sp", "itd3-cln")
PLANNERS = ("apf", "movebase")
END_TO_END = ("ipaprec-sac", "sac-sp", "itd3-cln")
REAL = ("RE1", "RE2")  # Table 5's two scenes (RE2-long goes beyond the paper)
REWARDS = ("r1", "r2", "r3")
TRAINING = ("train",)  # the envs of a training-curve comparison: the training world
NOISY = ("realistic", "harsh")  # the sensor levels of a drop from none
SR_UP_LR_DOWN: tuple[tuple[str, Better], ...] = (("SR", "higher"), ("LR", "lower"))
SR_UP_CR_DOWN: tuple[tuple[str, Better], ...] = (("SR", "higher"), ("CR", "lower"))
CLAIMS: tuple[Claim, ...] = (
    Claim(
        "prsa-generalization",
        "The proposed PRSA enhances the navigation success rate by about 17% in previously unseen "
        "environments.",
        "Conclusion; Table 4 and Fig. 9",
        "table4",
        # "traditional" are Raw and LN in the paper's own words (section 5.3); "17 %" of a rate: 17 points
        tuple(Comparison("SR", SENV_TEST, "prsa", other, size=17.0) for other in ("raw", "ln")),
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
        tuple(
            Comparison("MNR", DENV, "ours", other, better="lower", size=44.0, relative=True)
            for other in END_TO_END
        ),
    ),
    Claim(
        "lowest-mnr",
        "Furthermore, our method achieves the lowest MNR, attributed to the designed reward function ...",
        "Section 5.4; Fig. 11",
        "fig10",
        tuple(
            Comparison("MNR", (env,), "ours", other, better="lower")
            for env in DENV
            for other in (*PLANNERS, *END_TO_END)
        ),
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
        "icm-training-reward",
        "Training results illustrated in Fig. 7 show that regardless of the specific reward function, "
        "incorporating intrinsic rewards during training enhances the average reward level ...",
        "Section 5.2; Fig. 7 (train/R_Ae: mean over the training episodes of each seed)",
        "table3",
        tuple(Comparison("train/R_Ae", TRAINING, f"irsac-{r}", f"sac-{r}") for r in REWARDS),
    ),
    Claim(
        "icm-faster-learning",
        "... and accelerates the learning process.",
        "Section 5.2; Fig. 7 (train/R_Ae over the episodes of the first half of each run's env steps)",
        "table3",
        tuple(Comparison("train/R_Ae@first-half", TRAINING, f"irsac-{r}", f"sac-{r}") for r in REWARDS),
    ),
    Claim(
        "r1-training-risk",
        "This reward strategy, compared to other reward functions, shows reduced navigation risk "
        "(see Fig. 7) during training ...",
        "Section 5.2; Fig. 7 (train/total_risk: mean over the training episodes of each seed)",
        "table3",
        tuple(
            Comparison("train/total_risk", TRAINING, f"{algo}-r1", f"{algo}-{r}", better="lower")
            for algo in ("irsac", "sac")
            for r in ("r2", "r3")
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
        tuple(Comparison("SR", (env,), "prsa", "movebase", size=33.0) for env in REAL),
        SUBSTITUTE,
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
        SUBSTITUTE,
    ),
    Claim(
        "noise-robustness",
        "PRSA's SR drop under sensor noise is smaller than Raw's, LN's and Rec's.",
        "Section 5.5 (the sim-to-real transfer put down to PRSA's preprocessing); drop/SR: SR at none "
        "minus SR at the level, per task, over senv0-senv3 and denv0 at S, D1, D2 "
        "(experiments.toml robustness)",
        "robustness",
        tuple(
            Comparison(
                f"{DROP}SR", tuple(f"{w}:{level}" for w in (*SENV_ALL, *DENV)), "prsa", other, better="lower"
            )
            for level in NOISY
            for other in ("raw", "ln", "rec")
        ),
    ),
)


# =========================================================================== checking
def _training_values(store: Store, experiment: str) -> dict[tuple[str, str], dict[int, float]]:
    """Per (configuration, training metric): each seed's mean over its training episodes."""
    from prsa_cli.tracking.runs import latest_train_runs, metric_history

    out: dict[tuple[str, str], dict[int, float]] = {}
    metrics = {c.metric for claim in CLAIMS if claim.experiment == experiment for c in claim.comparisons}
    for run in latest_train_runs(store, experiment):
        for metric in sorted(m for m in metrics if m.startswith("train/")):
            key, _, part = metric.partition("@")
            points = {step: value for step, _, value in metric_history(store, run.run_id, key)}  # later wins
            if not points:
                continue
            steps = np.array(sorted(points), dtype=np.float64)
            values = np.array([points[int(x)] for x in steps])
            if part == "first-half":
                values = values[steps <= steps[-1] / 2.0]
            out.setdefault((run.configuration, metric), {})[run.seed] = float(values.mean())
    return out


def sampler(sets: Sequence[EvalSet], training: dict[tuple[str, str], dict[int, float]]) -> SampleOf:
    """The per-task (evaluation) or per-seed (training) sample of a configuration in a comparison."""

    def sample(configuration: str, c: Comparison) -> Sample:
        if c.metric.startswith("train/"):
            seeds = training.get((configuration, c.metric), {})
            if not seeds:
                return Sample((), ())
            return make_sample([np.array([[seeds[k]] for k in sorted(seeds)])], sorted(seeds))
        if c.metric.startswith(DROP):
            return drop_sample(sets, c.envs, c.metric, lambda s: s.configuration == configuration)
        return sample_of(sets, c.envs, c.metric, lambda s: s.configuration == configuration)[0]

    return sample


def check_claim(claim: Claim, sample: SampleOf) -> ClaimResult:
    """One claim: its comparisons, Holm-corrected together, and the verdict."""
    outcomes = [compare(sample, c) for c in claim.comparisons]
    apply_holm(outcomes)
    return ClaimResult(claim, outcomes, verdict_of(outcomes))


def check_claims(store: Store, *, skip_absent: bool = False) -> list[ClaimResult]:
    """Every claim of :data:`CLAIMS` against the runs in ``store``; with ``skip_absent``, only those
    whose MLflow experiment is in the store (a claim of an experiment never run is left out
    instead of shown pending: the reproduction lists only what its bundles hold)."""
    from prsa_cli.tracking.runs import latest_train_runs

    cache: dict[str, tuple[SampleOf, list[EvalSet], list[TrainRun]]] = {}
    looked_up: dict[str, RunRecord | None] = {}
    results = []
    for claim in CLAIMS:
        present = store.experiment(claim.experiment) is not None
        if skip_absent and not present:
            continue
        if claim.experiment not in cache:
            sets = collect_eval_sets(store, claim.experiment)[0] if present else []
            training = _training_values(store, claim.experiment) if present else {}
            trains = latest_train_runs(store, claim.experiment) if present else []
            cache[claim.experiment] = (sampler(sets, training), sets, trains)
        sample, sets, trains = cache[claim.experiment]
        result = check_claim(claim, sample)
        if present:
            result.provenance = _provenance(store, claim, sets, trains, looked_up)
        results.append(result)
    return results


def _provenance(
    store: Store,
    claim: Claim,
    sets: Sequence[EvalSet],
    trains: Sequence[TrainRun],
    looked_up: dict[str, RunRecord | None],
) -> Provenance:
    """The code behind the configurations a claim compares (evaluation or training runs)."""
    names = {c.a for c in claim.comparisons} | {c.b for c in claim.comparisons if c.b is not None}
    evaluated = any(not c.metric.startswith("train/") for c in claim.comparisons)
    mine = [s for s in sets if s.configuration in names] if evaluated else []
    curves = [r.run_id for r in trains if r.configuration in names and not evaluated]
    return provenance_of(
        store, [*curves, *(s.train_run for s in mine)], (s.eval_run for s in mine), looked_up
    )


def claims_markdown(results: Sequence[ClaimResult]) -> str:
    """The claims as Markdown: sentence, comparisons with their Holm-corrected intervals, verdict."""
    lines = [
        "# The paper's claims against the runs",
        "",
        "Generated by `prsa claims`; the rule: `prsa_cli/reporting/verdicts.py`. Each interval is a "
        "percentile interval of the hierarchical bootstrap (seeds, then tasks; paired by task), at "
        "the Holm-corrected level of its claim's comparisons. Side: where the interval lies "
        "(claimed side, wrong side, or across 0). Size: the paper's, against the measured gain. "
        "*: no resample varies (every seed and task alike). 'det.': the seeds' records are identical "
        "(a deterministic method), so only its tasks are resampled.",
        "",
        "| claim | verdict |",
        "|---|---|",
    ]
    lines += [
        f"| {r.claim.key}{' (substitute)' if r.claim.substitute else ''} | **{r.verdict}** |" for r in results
    ]
    for r in results:
        lines += ["", f"## {r.claim.key}: {r.verdict}", "", f"> {r.claim.sentence}", ""]
        lines += [f"({r.claim.where}; runs of MLflow experiment `{r.claim.experiment}`)", ""]
        if r.claim.substitute:
            lines += [f"Substitute: {r.claim.substitute}.", ""]
        if r.magnitude:
            lines += [f"Measured size: {r.magnitude}.", ""]
        if r.provenance is not None:
            lines += [r.provenance.text(), ""]
        lines += [
            "| comparison | a | b | a − b [interval] | level | seeds × tasks | side |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [_row(o) for o in r.outcomes]
    return "\n".join(lines) + "\n"


def _row(o: Outcome) -> str:
    c = o.comparison
    base = c.metric.removeprefix(DROP)  # a drop is in its metric's units
    digits = 1 if base in METRICS and METRICS[base].rate else 3
    if o.missing or o.estimate is None:
        return f"| {c.describe()} (missing: {', '.join(o.missing)}) | | | | | | missing |"
    a = o.a_mean.text(digits) if o.a_mean else ""
    b = o.b_mean.text(digits) if o.b_mean else f"{c.threshold:g}"
    e = o.estimate
    if np.isfinite(e.low):
        note = "*" if e.constant else ""
        diff = f"{signed(e.value, digits)} [{signed(e.low, digits)}, {signed(e.high, digits)}]{note}"
    else:
        diff = f"{signed(e.value, digits)} [n/a]"
    return f"| {c.describe()} | {a} | {b} | {diff} | {e.level * 100:.2f} % | {e.size()} | {o.side} |"
