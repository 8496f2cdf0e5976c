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

from prsa_cli.tracking import runs, tags
from prsa_cli.tracking.records import RunRecord
from prsa_cli.tracking.tags import Mode, RunStatus, RunType

if TYPE_CHECKING:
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


def _duration_s(run: RunRecord) -> float | None:
    if run.status != RunStatus.FINISHED or not run.end_ms:
        return None
    return float(run.end_ms - run.start_ms) / 1000.0


def costs(store: Store, experiments: Sequence[str] | None = None) -> list[ConfigurationCost]:
    """One row per (experiment, configuration), in first-run order."""
    everything = runs.all_runs(store, experiments=list(experiments) if experiments else None)
    rows: dict[tuple[str, str], ConfigurationCost] = {}
    for run in sorted(everything, key=lambda r: r.start_ms):
        kind = run.run_type
        if kind not in (RunType.TRAIN, RunType.EVAL):
            continue
        key = (run.experiment, run.configuration)
        row = rows.setdefault(key, ConfigurationCost(*key))
        seconds = _duration_s(run)
        if seconds is None or run.end_ms is None:
            continue
        row.first_start = min(row.first_start or run.start_ms / 1000, run.start_ms / 1000)
        row.last_end = max(row.last_end or 0.0, run.end_ms / 1000)
        if kind == RunType.EVAL:
            row.evaluations += 1
            row.eval_s += seconds
        elif run.mode == Mode.REUSED:
            row.reused += 1
        elif run.mode == Mode.TRAINED:
            row.trained += 1
            row.train_s += seconds
            row.train_cpu_s += seconds * int(run.tags.get(tags.THREADS, "1") or 1)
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
