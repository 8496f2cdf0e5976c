"""The evaluated record sets of an experiment: what every table, figure and claim is built from.

For each complete training run (the newest of each configuration and seed), the newest
FINISHED evaluation that covers an env wins; only evaluations of the deployment its
configuration declares count (an evaluation with ``prsa eval --shield on`` of a plain
configuration stays out of its table). Each set holds that evaluation's per-episode
records of one env (artifact ``records/<env>.json``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.evaluation.artifacts import artifact_name
from prsa_cli.experiments.spec import ReportSpec
from prsa_cli.tracking import runs
from prsa_cli.tracking.records import EvalRun, TrainRun

if TYPE_CHECKING:
    from prsa_cli.tracking.store import Store


@dataclass(frozen=True)
class EvalSet:
    """The records of one (configuration, seed, env) evaluation, with where they came from."""

    configuration: str
    label: str
    order: int
    seed: int
    env: str
    records: tuple[EpisodeRecord, ...]
    train_run: str
    eval_run: str


def row_position(run: TrainRun, positions: Mapping[str, int] | None = None) -> int:
    """Where a training run's configuration goes in a table: its place in the spec when the spec
    is known (``positions``), else the ``prsa.config_index`` it was trained with."""
    if not positions:
        return run.config_index
    return positions.get(run.configuration, len(positions) + run.config_index)


def _sets_of(
    store: Store, run: TrainRun, evals: Sequence[EvalRun], positions: Mapping[str, int] | None
) -> list[EvalSet]:
    """The record sets of one training run: per env, from its newest evaluation that has it."""
    out: list[EvalSet] = []
    covered: set[str] = set()
    for ev in runs.deployed_evaluations(run, evals):  # newest first
        for env in ev.env_labels:
            if env in covered:
                continue
            path = store.fetch_artifact(ev, f"records/{artifact_name(env)}.json")
            if path is None:
                continue
            covered.add(env)
            out.append(
                EvalSet(
                    configuration=run.configuration,
                    label=run.label,
                    order=row_position(run, positions),
                    seed=run.seed,
                    env=env,
                    records=tuple(m.read_records_json(path)),
                    train_run=run.run_id,
                    eval_run=ev.run_id,
                )
            )
    return out


def collect_eval_sets(
    store: Store, experiment: str, positions: Mapping[str, int] | None = None
) -> tuple[list[EvalSet], list[TrainRun]]:
    """Every (configuration, seed, env) record set of the latest evaluations in ``experiment``.

    Returns the sets and the training runs that had no evaluation at all; the sets are
    ordered by :func:`row_position`, label, seed and the spec's env order.
    """
    trains = runs.latest_train_runs(store, experiment)
    evals = runs.eval_runs(store, [experiment])
    sets: list[EvalSet] = []
    missing: list[TrainRun] = []
    for run in trains:
        mine = _sets_of(store, run, evals, positions)
        sets += mine
        if not mine:
            missing.append(run)
    order = {e: i for i, e in enumerate(_spec_env_order(trains))}
    sets.sort(key=lambda s: (s.order, s.label, s.seed, order.get(s.env, len(order))))
    return sets, missing


def _spec_env_order(trains: Sequence[TrainRun]) -> list[str]:
    for run in trains:
        labels = run.eval_env_labels
        if labels is not None:
            return labels
    return []


def report_of(trains: Sequence[TrainRun]) -> ReportSpec:
    """The report layout logged with the newest training run (tag ``prsa.report``)."""
    for run in sorted(trains, key=lambda r: -r.started_s):
        if run.report_json:
            return ReportSpec.model_validate_json(run.report_json)
    return ReportSpec()
