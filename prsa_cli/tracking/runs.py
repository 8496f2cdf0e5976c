"""The MLflow run layout of prsa, and every query of it. Queries return typed records.

Layout: one MLflow experiment per paper experiment; in it, a parent run per
configuration (``prsa.run_type = config``), a child run per seed
(``prsa.run_type = train``), and under a child, one run per ``prsa eval``
(``prsa.run_type = eval``).

A RUNNING run whose process is gone is "stale": on the same host the recorded pid
(and its start time) is checked directly; elsewhere the heartbeat tag, refreshed by
the logging thread every few seconds, must be younger than ``PRSA_STALE_AFTER_S``
(default 90 s).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from prsa_cli.errors import NotFoundError
from prsa_cli.tracking import tags as t
from prsa_cli.tracking.filters import tag_equals
from prsa_cli.tracking.logger import HEARTBEAT_TAG
from prsa_cli.tracking.provenance import hostname, process_alive
from prsa_cli.tracking.records import EvalRun, RunRecord, TrainRun, record_of
from prsa_cli.tracking.tags import Mode, RunStatus, RunType

if TYPE_CHECKING:
    from mlflow.entities import Run

    from prsa_cli.tracking.store import Store


def stale_after_s() -> float:
    try:
        return float(os.environ.get(t.STALE_AFTER_ENV, "90"))
    except ValueError:
        return 90.0


def display_status(run: RunRecord, now: float | None = None) -> RunStatus:
    """MLflow's status, except that a RUNNING run with no live process reads ``stale``."""
    if run.status != RunStatus.RUNNING:
        return run.status
    if run.host == hostname() and run.pid.isdigit():
        alive = process_alive(int(run.pid), run.tags.get(t.PID_START))
        return RunStatus.RUNNING if alive else RunStatus.STALE
    beat = run.tags.get(HEARTBEAT_TAG)
    try:
        last = float(beat) if beat else run.started_s
    except ValueError:
        last = run.started_s
    return RunStatus.STALE if (now or time.time()) - last > stale_after_s() else RunStatus.RUNNING


def is_complete(store: Store, run: Run | RunRecord) -> bool:
    """FINISHED with its final policy logged (the runner uploads it last, just before it marks
    the run FINISHED); an evaluation-only run (a planner) has no policy and needs none."""
    status = run.status if isinstance(run, RunRecord) else run.info.status
    if status != RunStatus.FINISHED:
        return False
    mode = run.mode if isinstance(run, RunRecord) else run.data.tags.get(t.MODE)
    if mode == Mode.EVALUATION_ONLY:
        return True
    return t.MODEL_ARTIFACT in store.list_artifacts(run, t.MODEL_ARTIFACT.rsplit("/", 1)[0])


def _record(store: Store, run: Run) -> RunRecord:
    """The record of ``run``; a training run's completeness is looked up (one folder listing)."""
    if run.data.tags.get(t.RUN_TYPE) == RunType.TRAIN:
        return record_of(run, complete=is_complete(store, run))
    return record_of(run)


def _search(store: Store, experiment_ids: list[str], filter_string: str, limit: int = 1000) -> list[Run]:
    """Every run matching ``filter_string``, newest first, over all result pages."""
    runs: list[Run] = []
    token: str | None = None
    while True:
        page = store.client.search_runs(
            experiment_ids,
            filter_string=filter_string,
            max_results=min(limit, 1000),
            order_by=["attributes.start_time DESC"],
            page_token=token,
        )
        runs.extend(page)
        token = page.token
        if not token or len(runs) >= limit:
            return runs[:limit]


def get_run(store: Store, run_id: str) -> RunRecord:
    """The run with id ``run_id`` (a unique prefix of at least 6 characters also works)."""
    run_id = run_id.strip()
    try:
        return _record(store, store.client.get_run(run_id))
    except Exception:  # MlflowException(RESOURCE_DOES_NOT_EXIST) or a malformed id
        pass
    if len(run_id) >= 6:
        matches = [r for r in all_runs(store) if r.run_id.startswith(run_id)]
        if len(matches) == 1:
            return matches[0]
        if len(matches) > 1:
            raise NotFoundError(
                f"run id prefix '{run_id}' matches {len(matches)} runs. Fix: give more characters "
                "(see prsa runs)."
            )
    raise NotFoundError(
        f"no run with id '{run_id}' in the tracking store {store.uri}. Fix: list the runs with "
        "prsa runs, and check MLFLOW_TRACKING_URI / PRSA_RUNS_DIR."
    )


def run_by_origin(store: Store, run_id: str) -> RunRecord | None:
    """The run first recorded as ``run_id``: that run, or its imported copy (whose
    ``prsa.bundle.origin_run`` names it); None when the store has neither."""
    try:
        return record_of(store.client.get_run(run_id))
    except Exception:  # MlflowException(RESOURCE_DOES_NOT_EXIST) or a malformed id
        pass
    exps = [e.experiment_id for e in store.prsa_experiments()]
    found = _search(store, exps, tag_equals(t.BUNDLE_ORIGIN, run_id), 1) if exps else []
    return record_of(found[0]) if found else None


def all_runs(
    store: Store, run_type: RunType | None = None, experiments: list[str] | None = None
) -> list[RunRecord]:
    """Every prsa run (of the named experiments, if given), newest first."""
    exps = store.prsa_experiments()
    if experiments is not None:
        exps = [e for e in exps if e.name in experiments]
    if not exps:
        return []
    filt = tag_equals(t.RUN_TYPE, run_type) if run_type else ""
    return [_record(store, r) for r in _search(store, [e.experiment_id for e in exps], filt, 10**9)]


def train_runs(store: Store, experiments: list[str] | None = None) -> list[TrainRun]:
    """Every training run (of the named experiments, if given), newest first."""
    return [r for r in all_runs(store, RunType.TRAIN, experiments) if isinstance(r, TrainRun)]


def eval_runs(store: Store, experiments: list[str] | None = None) -> list[EvalRun]:
    """Every evaluation run (of the named experiments, if given), newest first."""
    return [r for r in all_runs(store, RunType.EVAL, experiments) if isinstance(r, EvalRun)]


@dataclass(frozen=True)
class RunRow:
    """One row of ``prsa runs``."""

    run_id: str
    status: str
    experiment: str
    configuration: str
    seed: str
    run_type: str
    mode: str
    spec_hash: str
    step: int | None
    started: float
    duration_s: float | None  # end − start of a terminated run; None while it runs
    metrics: dict[str, float]
    parent: str | None

    def as_json(self) -> dict[str, Any]:
        return {
            "run_id": self.run_id,
            "status": self.status,
            "experiment": self.experiment,
            "configuration": self.configuration,
            "seed": self.seed,
            "run_type": self.run_type,
            "mode": self.mode,
            "spec_hash": self.spec_hash,
            "step": self.step,
            "started": self.started,
            "duration_s": self.duration_s,
            "parent": self.parent,
            "metrics": self.metrics,
        }


def run_row(run: RunRecord, now: float | None = None) -> RunRow:
    step = run.tags.get(t.STEP)
    return RunRow(
        run_id=run.run_id,
        status=str(display_status(run, now)),
        experiment=run.experiment,
        configuration=run.configuration,
        seed=run.seed_text,
        run_type=run.run_type,
        mode=run.mode,
        spec_hash=run.tags.get(t.SPEC_HASH, run.tags.get(t.CONFIG_HASH, "")),
        step=int(step) if step and step.isdigit() else None,
        started=run.started_s,
        duration_s=run.duration_s,
        metrics=dict(run.metrics),
        parent=run.parent,
    )


# ---- one definition of each run fact -------------------------------------------------------


def deployed_evaluations(train: TrainRun, evals: Iterable[EvalRun]) -> list[EvalRun]:
    """The FINISHED evaluations of training run ``train`` in the deployment its configuration
    declares (shield / guidance: an evaluation with ``prsa eval --shield on`` of a plain
    configuration is not one of them), newest first: what a table reads, env by env."""
    mine = [
        e
        for e in evals
        if e.source_run == train.run_id and e.finished and e.eval_variant == train.eval_variant
    ]
    return sorted(mine, key=lambda r: (-r.started_s, r.run_id))


def training_runs(store: Store, experiment_id: str, spec_hash: str) -> list[TrainRun]:
    """The training runs of one spec hash (one configuration at one seed), newest first."""
    filt = f"{tag_equals(t.SPEC_HASH, spec_hash)} and {tag_equals(t.RUN_TYPE, RunType.TRAIN)}"
    return [
        r
        for r in (_record(store, x) for x in _search(store, [experiment_id], filt))
        if isinstance(r, TrainRun)
    ]


def training_runs_of(store: Store, experiment_id: str, configuration: str, seed: int) -> list[TrainRun]:
    """The training runs of one configuration at one seed (any spec hash), newest first."""
    filt = (
        f"{tag_equals(t.RUN_TYPE, RunType.TRAIN)} and {tag_equals(t.CONFIGURATION, configuration)} "
        f"and {tag_equals(t.SEED, str(seed))}"
    )
    return [
        r
        for r in (_record(store, x) for x in _search(store, [experiment_id], filt))
        if isinstance(r, TrainRun)
    ]


def complete_training_run(store: Store, experiment_id: str, spec_hash: str) -> TrainRun | None:
    """The newest complete training run of a spec hash: what `prsa train` and `prsa sweep` skip."""
    return next((r for r in training_runs(store, experiment_id, spec_hash) if r.complete), None)


def unfinished_training_runs(store: Store, experiment_id: str, spec_hash: str) -> list[TrainRun]:
    """The training runs of a spec hash that did not finish (a sweep resumes the newest)."""
    return [r for r in training_runs(store, experiment_id, spec_hash) if not r.finished]


def latest_train_runs(store: Store, experiment: str) -> list[TrainRun]:
    """The newest complete training run of each (configuration, seed) in ``experiment``."""
    if store.experiment(experiment) is None:
        raise NotFoundError(
            f"no MLflow experiment '{experiment}' in {store.uri}. Fix: train it first "
            f"(prsa train experiments.toml --exp {experiment}), or check MLFLOW_TRACKING_URI."
        )
    best: dict[tuple[str, str], TrainRun] = {}
    for run in train_runs(store, [experiment]):  # newest first
        if run.complete:
            best.setdefault((run.configuration, run.seed_text), run)
    return list(best.values())


def complete_children(store: Store, config_run_id: str) -> list[TrainRun]:
    """The complete training runs under a configuration run, newest first."""
    return [r for r in train_runs(store) if r.parent == config_run_id and r.complete]


def config_run(store: Store, experiment_id: str, config_hash: str) -> str | None:
    """The id of the configuration run with ``config_hash``, if one exists."""
    filt = f"{tag_equals(t.RUN_TYPE, RunType.CONFIG)} and {tag_equals(t.CONFIG_HASH, config_hash)}"
    found = _search(store, [experiment_id], filt, limit=1)
    return str(found[0].info.run_id) if found else None


def shipped_policy_run(store: Store, experiment_id: str, policy_sha: str) -> str | None:
    """The id of the run that records a shipped policy file (by its sha256), if one exists."""
    filt = f"{tag_equals(t.POLICY_SHA, policy_sha)} and {tag_equals(t.RUN_TYPE, RunType.TRAIN)}"
    found = _search(store, [experiment_id], filt, limit=1)
    return str(found[0].info.run_id) if found else None


def metric_history(store: Store, run_id: str, key: str) -> list[tuple[int, int, float]]:
    """Every point of metric ``key``: (step, timestamp [ms], value), in step order."""
    points = sorted(store.client.get_metric_history(run_id, key), key=lambda p: (p.step, p.timestamp))
    return [(int(p.step), int(p.timestamp), float(p.value)) for p in points]


def span_children(store: Store, run_id: str) -> None:
    """End the configuration run above ``run_id`` (a training or evaluation run that just
    ended) no earlier than its last descendant, so that its duration spans its seeds.

    The configuration run is created before its seeds, so its start already precedes theirs.
    The end is the maximum over all descendants, recomputed each time, so two seeds ending
    at once cannot leave it short.
    """
    try:
        run = store.client.get_run(run_id)
        top = run
        while top.data.tags.get(t.RUN_TYPE) != RunType.CONFIG and top.data.tags.get(t.PARENT):
            top = store.client.get_run(top.data.tags[t.PARENT])
        if top.data.tags.get(t.RUN_TYPE) != RunType.CONFIG:
            return
        exp = [top.info.experiment_id]
        seeds = _search(store, exp, tag_equals(t.PARENT, top.info.run_id))
        ends = [r.info.end_time for r in seeds if r.info.end_time]
        for seed_run in seeds:
            below = _search(store, exp, tag_equals(t.PARENT, seed_run.info.run_id))
            ends += [r.info.end_time for r in below if r.info.end_time]
        if ends and (top.info.end_time or 0) < max(ends):
            store.client.set_terminated(top.info.run_id, RunStatus.FINISHED, end_time=max(ends))
    except Exception:  # bookkeeping for the UI only: never fail a run over it
        return


def belongs_to_attempt(run: RunRecord, resumed_run_id: str | None, attempt_started_at: float) -> bool:
    """Whether ``run`` is an attempt's own: the run it resumed, or one it created (started no
    earlier than the attempt, give or take the store's clock: ``ATTEMPT_CLOCK_SLACK_S``)."""
    if run.run_id == resumed_run_id:
        return True
    return bool(run.started_s >= attempt_started_at - t.ATTEMPT_CLOCK_SLACK_S)


def running_training_runs(store: Store, experiment_id: str) -> list[TrainRun]:
    """The training runs MLflow has as RUNNING (live or stale), newest first."""
    filt = f"{tag_equals(t.RUN_TYPE, RunType.TRAIN)} and attributes.status = '{RunStatus.RUNNING}'"
    return [
        r for r in (record_of(x) for x in _search(store, [experiment_id], filt)) if isinstance(r, TrainRun)
    ]


def finished_evaluation_of(store: Store, experiment_id: str, run_id: str) -> str | None:
    """The id of the newest FINISHED ``prsa eval`` run of training run ``run_id``, if any."""
    filt = (
        f"{tag_equals(t.SOURCE_RUN, run_id)} and {tag_equals(t.RUN_TYPE, RunType.EVAL)} "
        f"and attributes.status = '{RunStatus.FINISHED}'"
    )
    found = _search(store, [experiment_id], filt, limit=1)
    return str(found[0].info.run_id) if found else None
