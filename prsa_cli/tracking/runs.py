"""The MLflow run layout of prsa, run lookup, and liveness ("stale" runs).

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
from prsa_cli.tracking.logger import HEARTBEAT_TAG
from prsa_cli.tracking.provenance import hostname, process_alive

if TYPE_CHECKING:
    from mlflow.entities import Run

    from prsa_cli.tracking.store import Store

# tag keys
RUN_TYPE = "prsa.run_type"  # config | train | eval
EXPERIMENT = "prsa.experiment"
CONFIGURATION = "prsa.configuration"
SEED = "prsa.seed"
SPEC_HASH = "prsa.spec_hash"
CONFIG_HASH = "prsa.config_hash"
ALGORITHM = "prsa.algorithm"
MODE = "prsa.mode"  # trained | evaluation-only | reused
EVAL_VARIANT = (
    "prsa.eval_variant"  # an evaluation with the shield and/or map guidance: 'shield', 'guide', ...
)
POLICY_FROM = "prsa.policy_from"  # a reused run: the training run whose policy and curves it took
POLICY_SHA = "prsa.policy_sha256"  # a shipped-policy run (prsa eval --model --log): its policy file
SOURCE_RUN = "prsa.source_run"  # eval run -> the train run it evaluated
ENVS = "prsa.envs"  # eval run: comma-separated env labels
HOST = "prsa.host"
PID = "prsa.pid"
PID_START = "prsa.pid_start"
STEP = "prsa.step"
CHECKPOINT = "prsa.checkpoint"  # local path of the latest checkpoint
LABEL = "prsa.label"  # the configuration's display label (tables, figures)
CONFIG_INDEX = "prsa.config_index"  # its position in the experiment (table row order)
REPORT = "prsa.report"  # the experiment's report spec, as JSON
EVAL_ENVS = "prsa.eval_envs"  # JSON list of the evaluation scenario labels
GIT_COMMIT = "prsa.git_commit"
GIT_DIRTY = "prsa.git_dirty"
THREADS = "prsa.threads"
VERSIONS = "prsa.versions"  # JSON {package: version}
RESUMES = "prsa.resumes"  # how many times the run was resumed
CHECKPOINT_STEP = "prsa.checkpoint_step"
LAST_EVAL_SR = "prsa.last_eval_sr"  # SR of the latest periodic evaluation
STOPPED_BY = "prsa.stopped_by"  # signals that stopped a run (KILLED: resumable)
ERROR = "prsa.error"
SWEEP_WORKER_DIED = "prsa.sweep.worker_died"  # on a run whose worker died: why
SWEEP_ATTEMPTS = "prsa.sweep.attempts"  # on a sweep's run: attempts it took
SWEEP_SUPERSEDED = "prsa.sweep.superseded"  # on a run that could not resume: why, and by which run
BUNDLE_ORIGIN = "prsa.bundle.origin_run"  # an imported run: its id where it was first recorded
BUNDLE_SOURCE = "prsa.bundle.source"  # an imported run: the bundle file and its sha256
PARENT = "mlflow.parentRunId"
RUN_NAME = "mlflow.runName"

STALE_AFTER_ENV = "PRSA_STALE_AFTER_S"
MODEL_ARTIFACT = "model/final.pt"  # the final policy: uploaded last, so also the "done" marker
ATTEMPT_CLOCK_SLACK_S = 5.0  # [s] a run started this much before its attempt still belongs to it


def stale_after_s() -> float:
    try:
        return float(os.environ.get(STALE_AFTER_ENV, "90"))
    except ValueError:
        return 90.0


def display_status(run: Run, now: float | None = None) -> str:
    """MLflow's status, except that a RUNNING run with no live process reads ``stale``."""
    status = str(run.info.status)
    if status != "RUNNING":
        return status
    tags = run.data.tags
    if tags.get(HOST) == hostname() and tags.get(PID, "").isdigit():
        return "RUNNING" if process_alive(int(tags[PID]), tags.get(PID_START)) else "stale"
    beat = tags.get(HEARTBEAT_TAG)
    try:
        last = float(beat) if beat else run.info.start_time / 1000.0
    except ValueError:
        last = run.info.start_time / 1000.0
    return "stale" if (now or time.time()) - last > stale_after_s() else "RUNNING"


def get_run(store: Store, run_id: str) -> Run:
    """The run with id ``run_id`` (a unique prefix of at least 6 characters also works)."""
    run_id = run_id.strip()
    try:
        return store.client.get_run(run_id)
    except Exception:  # MlflowException(RESOURCE_DOES_NOT_EXIST) or a malformed id
        pass
    if len(run_id) >= 6:
        matches = [r for r in all_runs(store) if r.info.run_id.startswith(run_id)]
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


def all_runs(store: Store, run_type: str | None = None, experiments: list[str] | None = None) -> list[Run]:
    """Every prsa run (of the named experiments, if given), newest first."""
    exps = store.prsa_experiments()
    if experiments is not None:
        exps = [e for e in exps if e.name in experiments]
    if not exps:
        return []
    filt = f"tags.`{RUN_TYPE}` = '{run_type}'" if run_type else ""
    runs: list[Run] = []
    token: str | None = None
    while True:
        page = store.client.search_runs(
            [e.experiment_id for e in exps],
            filter_string=filt,
            max_results=1000,
            order_by=["attributes.start_time DESC"],
            page_token=token,
        )
        runs.extend(page)
        token = page.token
        if not token:
            return runs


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


def deployed_evaluations(train: Run, evals: Iterable[Run]) -> list[Run]:
    """The FINISHED evaluations of training run ``train`` in the deployment its configuration
    declares (shield / guidance: an evaluation with ``prsa eval --shield on`` of a plain
    configuration is not one of them), newest first: what a table reads, env by env."""
    rid, variant = train.info.run_id, train.data.tags.get(EVAL_VARIANT, "")
    mine = [
        e
        for e in evals
        if e.data.tags.get(SOURCE_RUN) == rid
        and e.info.status == "FINISHED"
        and e.data.tags.get(EVAL_VARIANT, "") == variant
    ]
    return sorted(mine, key=lambda r: (-r.info.start_time, r.info.run_id))


def run_row(run: Run, now: float | None = None) -> RunRow:
    tags = run.data.tags
    step = tags.get(STEP)
    return RunRow(
        run_id=run.info.run_id,
        status=display_status(run, now),
        experiment=tags.get(EXPERIMENT, ""),
        configuration=tags.get(CONFIGURATION, ""),
        seed=tags.get(SEED, ""),
        run_type=tags.get(RUN_TYPE, ""),
        mode=tags.get(MODE, ""),
        spec_hash=tags.get(SPEC_HASH, tags.get(CONFIG_HASH, "")),
        step=int(step) if step and step.isdigit() else None,
        started=run.info.start_time / 1000.0,
        duration_s=(run.info.end_time - run.info.start_time) / 1000.0 if run.info.end_time else None,
        metrics=dict(run.data.metrics),
        parent=tags.get(PARENT),
    )


# ---- one definition of each run fact -------------------------------------------------------


def training_runs(store: Store, experiment_id: str, spec_hash: str) -> list[Run]:
    """The training runs of one spec hash (one configuration at one seed), newest first."""
    return list(
        store.client.search_runs(
            [experiment_id],
            filter_string=f"tags.`{SPEC_HASH}` = '{spec_hash}' and tags.`{RUN_TYPE}` = 'train'",
            order_by=["attributes.start_time DESC"],
            max_results=1000,
        )
    )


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
        while top.data.tags.get(RUN_TYPE) != "config" and top.data.tags.get(PARENT):
            top = store.client.get_run(top.data.tags[PARENT])
        if top.data.tags.get(RUN_TYPE) != "config":
            return
        exp = [top.info.experiment_id]
        seeds = store.client.search_runs(
            exp, filter_string=f"tags.`{PARENT}` = '{top.info.run_id}'", max_results=1000
        )
        ends = [r.info.end_time for r in seeds if r.info.end_time]
        for seed_run in seeds:
            below = store.client.search_runs(
                exp, filter_string=f"tags.`{PARENT}` = '{seed_run.info.run_id}'", max_results=1000
            )
            ends += [r.info.end_time for r in below if r.info.end_time]
        if ends and (top.info.end_time or 0) < max(ends):
            store.client.set_terminated(top.info.run_id, "FINISHED", end_time=max(ends))
    except Exception:  # bookkeeping for the UI only: never fail a run over it
        return


def training_runs_of(store: Store, experiment_id: str, configuration: str, seed: int) -> list[Run]:
    """The training runs of one configuration at one seed (any spec hash), newest first."""
    return list(
        store.client.search_runs(
            [experiment_id],
            filter_string=f"tags.`{RUN_TYPE}` = 'train' and tags.`{CONFIGURATION}` = '{configuration}' "
            f"and tags.`{SEED}` = '{seed}'",
            order_by=["attributes.start_time DESC"],
            max_results=1000,
        )
    )


def is_complete(store: Store, run: Run) -> bool:
    """FINISHED with its final policy logged (the runner uploads it last, just before it marks
    the run FINISHED); an evaluation-only run (a planner) has no policy and needs none."""
    if run.info.status != "FINISHED":
        return False
    if run.data.tags.get(MODE) == "evaluation-only":
        return True
    return MODEL_ARTIFACT in store.list_artifacts(run, MODEL_ARTIFACT.rsplit("/", 1)[0])


def complete_training_run(store: Store, experiment_id: str, spec_hash: str) -> Run | None:
    """The newest complete training run of a spec hash: what `prsa train` and `prsa sweep` skip."""
    return next((r for r in training_runs(store, experiment_id, spec_hash) if is_complete(store, r)), None)


def belongs_to_attempt(run: Run, resumed_run_id: str | None, attempt_started_at: float) -> bool:
    """Whether ``run`` is an attempt's own: the run it resumed, or one it created (started no
    earlier than the attempt, give or take the store's clock: ``ATTEMPT_CLOCK_SLACK_S``)."""
    if run.info.run_id == resumed_run_id:
        return True
    return bool(run.info.start_time / 1000.0 >= attempt_started_at - ATTEMPT_CLOCK_SLACK_S)


@dataclass(frozen=True)
class RunProgress:
    """What a training run's tags say of its progress."""

    step: int  # env steps done
    last_sr: float | None  # SR of the latest periodic evaluation


def run_progress(run: Run) -> RunProgress:
    step = run.data.tags.get(STEP, "0")
    sr = run.data.tags.get(LAST_EVAL_SR)
    return RunProgress(int(step) if step.isdigit() else 0, float(sr) if sr else None)
