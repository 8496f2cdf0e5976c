"""What the tracked runs cost: wall time per configuration, from each run's own start and end.

``prsa cost`` sums, per (experiment, configuration), the wall time of its finished
training runs (start to end as MLflow recorded them, resumes included) and of its
evaluation runs. A run that reused another's policy (``policy_from``) took no training
and is counted apart, so a policy trained once is paid for once. CPU time is wall time
times the run's torch threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from prsa_cli.tracking import runs as tags

if TYPE_CHECKING:
    from mlflow.entities import Run

    from prsa_cli.tracking.store import Store


@dataclass
class ConfigurationCost:
    experiment: str
    configuration: str
    trained: int = 0  # finished training runs
    reused: int = 0  # finished runs that took another run's policy
    evaluations: int = 0  # finished evaluation runs
    train_s: float = 0.0  # [s] summed wall time of the training runs
    train_cpu_s: float = 0.0  # [s] wall time × threads
    eval_s: float = 0.0  # [s] summed wall time of the evaluation runs
    first_start: float | None = None  # [s since the epoch]
    last_end: float | None = None

    def as_json(self) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "configuration": self.configuration,
            "trained": self.trained,
            "reused": self.reused,
            "evaluations": self.evaluations,
            "train_min": self.train_s / 60.0,
            "train_cpu_min": self.train_cpu_s / 60.0,
            "eval_min": self.eval_s / 60.0,
        }


def _duration_s(run: Run) -> float | None:
    if run.info.status != "FINISHED" or not run.info.end_time:
        return None
    return float(run.info.end_time - run.info.start_time) / 1000.0


def costs(store: Store, experiments: Sequence[str] | None = None) -> list[ConfigurationCost]:
    """One row per (experiment, configuration), in first-run order."""
    everything = tags.all_runs(store, experiments=list(experiments) if experiments else None)
    rows: dict[tuple[str, str], ConfigurationCost] = {}
    for run in sorted(everything, key=lambda r: r.info.start_time):
        t = run.data.tags
        kind = t.get(tags.RUN_TYPE)
        if kind not in ("train", "eval"):
            continue
        key = (t.get(tags.EXPERIMENT, ""), t.get(tags.CONFIGURATION, ""))
        row = rows.setdefault(key, ConfigurationCost(*key))
        seconds = _duration_s(run)
        if seconds is None:
            continue
        row.first_start = min(row.first_start or run.info.start_time / 1000, run.info.start_time / 1000)
        row.last_end = max(row.last_end or 0.0, run.info.end_time / 1000)
        if kind == "eval":
            row.evaluations += 1
            row.eval_s += seconds
        elif t.get(tags.MODE) == "reused":
            row.reused += 1
        elif t.get(tags.MODE) == "trained":
            row.trained += 1
            row.train_s += seconds
            row.train_cpu_s += seconds * int(t.get(tags.THREADS, "1") or 1)
    return list(rows.values())


def totals(rows: Sequence[ConfigurationCost]) -> ConfigurationCost:
    total = ConfigurationCost("all", "all")
    for r in rows:
        total.trained += r.trained
        total.reused += r.reused
        total.evaluations += r.evaluations
        total.train_s += r.train_s
        total.train_cpu_s += r.train_cpu_s
        total.eval_s += r.eval_s
    return total


def cost_markdown(rows: Sequence[ConfigurationCost]) -> str:
    lines = [
        "| experiment | configuration | trained runs | reused | train wall (min) | train CPU (min) "
        "| evaluations | eval wall (min) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in [*rows, totals(rows)]:
        lines.append(
            f"| {r.experiment} | {r.configuration} | {r.trained} | {r.reused} | {r.train_s / 60:.1f} "
            f"| {r.train_cpu_s / 60:.1f} | {r.evaluations} | {r.eval_s / 60:.1f} |"
        )
    return "\n".join(lines) + "\n"
