"""The worker side of ``prsa sweep``: a job as a worker receives it, what it reports back,
and :func:`run_job`, the entry point every backend runs (see :mod:`prsa_cli.experiments.sweep.driver`
for the driver). Also the options that the driver and the backends both read.

Every job calls the same functions as ``prsa train`` and ``prsa resume``
(:func:`~prsa_cli.experiments.training.train_run`, :func:`~prsa_cli.experiments.resume.resume_run`)
and, with ``evaluate``, the one of ``prsa eval``; no training logic lives here.
"""

from __future__ import annotations

import os
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Literal

from prsa_cli.errors import CheckpointError, InputError, PrsaError
from prsa_cli.experiments.run_result import SKIPPED, Outcome, RunResult
from prsa_cli.tracking import runs, writes
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.tags import RunStatus

if TYPE_CHECKING:
    from prsa_cli.experiments.spec import RunSpec
    from prsa_cli.tracking.store import Store

BackendName = Literal["local", "ray"]
OrderName = Literal["longest", "spec"]


@dataclass(frozen=True)
class SweepOptions:
    """How ``prsa sweep`` spreads an experiment's jobs."""

    backend: BackendName = "local"
    address: str | None = None  # Ray: an existing cluster ("auto", "HOST:PORT", "ray://HOST:PORT")
    max_parallel: int | None = None  # default: as many jobs as the CPUs hold
    cpus_per_job: int | None = None  # default: the spec's torch threads (algorithm.threads)
    gpus_per_job: float = 0.0  # Ray only
    retries: int = 2  # attempts after the first, for a job whose worker died
    resume: bool = False  # unfinished jobs continue their run from its checkpoint
    evaluate: bool = False  # `prsa eval` each trained job in its worker
    order: OrderName = "longest"  # longest expected job first, or the specs' order (schedule.py)
    poll_s: float = 1.0  # [s] the driver's wait between looks at the workers


def machine_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Job:
    """One (configuration, seed) as a worker receives it: plain, picklable data."""

    name: str  # "<configuration> s<seed>"
    configuration: str
    seed: int
    spec_hash: str
    run_spec_json: str  # the resolved RunSpec (what the run logs as spec.json)
    report_json: str
    parent_id: str
    config_index: int
    resume_run_id: str | None = None  # continue this run from its checkpoint instead of a new run
    evaluate: bool = False  # then `prsa eval` it on its spec's evaluation envs
    env: tuple[tuple[str, str], ...] = ()  # environment of the worker (tracking URI, runs folder)


@dataclass(frozen=True)
class JobOutcome:
    """What a worker reports back (also built by the driver for a job it could not run)."""

    name: str
    status: Outcome
    run_id: str | None
    steps: int
    last_sr: float | None
    message: str = ""
    eval_run: str | None = None
    host: str = ""
    pid: int = 0
    wall_s: float = 0.0


def run_job(job: Job, should_stop: Callable[[], bool] | None = None) -> JobOutcome:
    """Train (or resume) one job, evaluate it if asked; never raises.

    This is the worker entry point of every backend. ``should_stop`` tells whether a stop
    was requested before training started (the runner handles SIGINT/SIGTERM from then on).
    """
    from prsa_cli.tracking.provenance import hostname

    t0 = time.monotonic()
    os.environ.update(dict(job.env))
    try:
        outcome = _run_job(job, should_stop or (lambda: False))
    except KeyboardInterrupt:  # Ray's cancel before the runner's signal handler is in place
        outcome = JobOutcome(job.name, RunStatus.KILLED, None, 0, None, "stopped before training started")
    except PrsaError as exc:
        outcome = JobOutcome(job.name, RunStatus.FAILED, None, 0, None, exc.message)
    except Exception as exc:  # a bug or a library failure: report it, the driver decides
        tail = "".join(traceback.format_exception(exc)[-3:]).strip()
        outcome = JobOutcome(
            job.name, RunStatus.FAILED, None, 0, None, f"{type(exc).__name__}: {exc}\n{tail}"
        )
    return replace(outcome, wall_s=time.monotonic() - t0, host=hostname(), pid=os.getpid())


def _run_job(job: Job, should_stop: Callable[[], bool]) -> JobOutcome:
    from prsa_cli.experiments.spec import load_run_spec
    from prsa_cli.tracking.store import Store

    store = Store.open(create=False)
    run_spec = load_run_spec(job.run_spec_json, f"sweep job {job.name}")
    if run_spec.spec_hash != job.spec_hash:
        raise InputError(f"sweep job {job.name}: its spec does not match its spec hash (prsa version skew?).")
    experiment_id = store.ensure_experiment(run_spec.experiment)
    done = runs.complete_training_run(store, experiment_id, job.spec_hash)
    result: RunResult
    if done is not None:  # finished by an earlier attempt whose worker died before reporting
        result = _result_of(done, job, SKIPPED)
    elif should_stop():
        return JobOutcome(
            job.name, RunStatus.KILLED, job.resume_run_id, 0, None, "stopped before training started"
        )
    elif job.resume_run_id is not None:
        result = _resume_or_retrain(store, job, run_spec)
    else:
        result = _train(store, job, run_spec)
    eval_run: str | None = None
    if job.evaluate and result.status in (RunStatus.FINISHED, SKIPPED):
        eval_run = runs.finished_evaluation_of(store, experiment_id, result.run_id)
        if eval_run is None:
            from prsa_cli.experiments.tracked_evaluation import evaluate_runs

            eval_run = evaluate_runs(run_ids=[result.run_id], experiment=None)[0].eval_run
    return JobOutcome(job.name, result.status, result.run_id, result.steps, result.last_sr, "", eval_run)


def _train(store: Store, job: Job, run_spec: RunSpec) -> RunResult:
    from prsa_cli.experiments import training
    from prsa_cli.experiments.spec import ReportSpec

    report = ReportSpec.model_validate_json(job.report_json)
    return training.train_run(
        store, run_spec, parent_id=job.parent_id, report=report, config_index=job.config_index
    )


def _resume_or_retrain(store: Store, job: Job, run_spec: RunSpec) -> RunResult:
    """``prsa resume`` of the job's run; a run with no usable checkpoint here is trained afresh.

    A checkpoint (with the replay buffer) stays on the machine that wrote it, so a retry that
    lands on another node, or a worker that died before its first checkpoint, starts over in
    a new run; the old run is left FAILED with a tag that says why.
    """
    from prsa_cli.experiments.resume import resume_run

    assert job.resume_run_id is not None, "only a job with a run to resume gets here"
    try:
        return resume_run(job.resume_run_id)
    except CheckpointError as exc:
        reason = exc.message
    writes.mark_superseded(store, job.resume_run_id, reason)
    return _train(store, job, run_spec)


def _result_of(run: TrainRun, job: Job, status: Outcome) -> RunResult:
    return RunResult(run.run_id, job.configuration, job.seed, status, run.step, run.last_sr)
