"""``prsa sweep``: every (configuration, seed) of an experiment as a background job.

The driver (this module) does, in order:

1. classify each job from the tracking store, read-only: *finished* (skipped; with
   ``evaluate``, evaluated if it has no evaluation yet), *unfinished* (resumed from its
   checkpoint with ``resume``, else trained afresh, as ``prsa train`` would), or *live*
   (a RUNNING run whose process is alive: the sweep refuses to start a second copy);
2. open the backend (:mod:`prsa_cli.experiments.sweep.backends`: a local pool of
   spawned processes, or a Ray cluster);
3. create the MLflow experiment and one parent run per configuration with
   :func:`~prsa_cli.experiments.training.prepare`, before any job starts, so parallel
   workers never race on a fresh store;
4. keep at most ``max_parallel`` jobs running, show one live view (queued, running,
   done, failed; each job's step and last evaluation SR, read from the runs' tags), and
   end with a summary.

Every job runs :func:`run_job` in a worker. It calls the same functions as ``prsa train``
and ``prsa resume`` (:func:`~prsa_cli.experiments.training.train_run`,
:func:`~prsa_cli.experiments.resume.resume_run`) and, with ``evaluate``, the one of
``prsa eval`` (:func:`~prsa_cli.experiments.tracked_evaluation.evaluate_runs`); no training
logic lives here. So the same spec, seed and thread count give the same metrics in
``prsa train``, on the pool and on Ray.

Faults. A job whose worker dies (killed, out of memory, node lost) is retried up to
``retries`` times: the driver marks the dead attempt's run FAILED (tag
``prsa.sweep.worker_died``) and the next attempt resumes that run from its newest local
checkpoint. Checkpoints are taken at episode boundaries, so the resumed run ends with
the same metrics as an uninterrupted one. A job is *finished* when its child run is
FINISHED and holds ``model/final.pt`` (the runner's done marker: it is uploaded last,
just before the run is marked FINISHED; planners, which are not trained, have none). A
worker re-checks this before it trains, and the driver before it retries, so nothing
finished runs twice, even when a worker dies after finishing but before reporting.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

from prsa_cli.errors import InputError
from prsa_cli.experiments.sweep.jobs import (
    Job,
    JobOutcome,
    SweepOptions,
    machine_cpus,
)
from prsa_cli.tracking import runs, tags, writes
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.tags import RESUMABLE, RunStatus

if TYPE_CHECKING:
    from prsa_cli.experiments.run_result import Outcome
    from prsa_cli.experiments.spec import ExperimentSpec
    from prsa_cli.experiments.sweep.backends import Backend
    from prsa_cli.tracking.store import Store


JobStatus = Literal[
    "queued", "running", "cancelled", RunStatus.FINISHED, "skipped", RunStatus.KILLED, RunStatus.FAILED
]
"""A job's one status: queued → running → an :data:`Outcome` (FINISHED, skipped, KILLED, FAILED),
or cancelled (a queued job that a stop kept from starting)."""

PROGRESS_EVERY_S = 2.0  # [s] between reads of the runs' progress tags (the runs' logger writes every 2 s)
REINTERRUPT_EVERY_S = 5.0  # [s] a stop request is repeated while a job has not stopped


# =========================================================================== the driver
@dataclass
class JobState:
    """The driver's view of one job."""

    job: Job
    total_steps: int
    status: JobStatus = "queued"
    attempts: int = 0
    run_id: str | None = None
    steps: int = 0
    last_sr: float | None = None
    message: str = ""
    eval_run: str | None = None
    started_at: float = 0.0  # [s] wall clock of the current attempt's start
    wall_s: float = 0.0


@dataclass
class SweepResult:
    experiment: str
    backend: str
    description: str
    jobs: list[JobState] = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0

    @property
    def failed(self) -> list[JobState]:
        return [j for j in self.jobs if j.status == RunStatus.FAILED]


def threads_of(spec: ExperimentSpec) -> int:
    """The torch threads of the experiment's most threaded configuration."""
    return max(c.threads for c in spec.configurations)


def check_options(spec: ExperimentSpec, options: SweepOptions) -> int:
    """Validate the options against the spec; returns the CPUs reserved per job."""
    threads = threads_of(spec)
    cpus = options.cpus_per_job or threads
    if cpus < threads:
        worst = max(spec.configurations, key=lambda c: c.threads)
        raise InputError(
            f"--cpus-per-job {cpus} is fewer than the {threads} torch threads of configuration "
            f"'{worst.name}' (algorithm.threads): the jobs would oversubscribe the cores. Fix: "
            f"--cpus-per-job {threads}, or --set algorithm.threads={cpus} (that changes the spec hash "
            "and the results: the thread count is part of the determinism key)."
        )
    if options.backend == "local":
        if options.address is not None:
            raise InputError("--address needs --backend ray. Fix: add --backend ray, or drop --address.")
        if options.gpus_per_job:
            raise InputError("--gpus-per-job needs --backend ray (the local pool schedules CPUs only).")
        if cpus > machine_cpus():
            raise InputError(
                f"--cpus-per-job {cpus} exceeds the {machine_cpus()} CPUs of this machine. "
                f"Fix: --cpus-per-job {machine_cpus()} or fewer."
            )
    return cpus


def plan_jobs(store: Store | None, spec: ExperimentSpec, options: SweepOptions) -> list[JobState]:
    """One job per (configuration, seed), classified from the store (read-only).

    Finished jobs are "done" (status "skipped"), except that with ``evaluate`` one that has no
    evaluation yet stays queued: its worker finds it finished and only evaluates it.
    """
    found = store.experiment(spec.tracking_name) if store is not None else None
    states: list[JobState] = []
    live: list[str] = []
    for run_spec in spec.runs():
        config = run_spec.configuration
        job = Job(
            name=f"{config.name} s{run_spec.seed}",
            configuration=config.name,
            seed=run_spec.seed,
            spec_hash=run_spec.spec_hash,
            run_spec_json=run_spec.model_dump_json(),
            report_json=spec.report.model_dump_json(),
            parent_id="",  # known after prepare()
            config_index=spec.position(config.name),
            evaluate=options.evaluate,
        )
        state = JobState(job, 0 if config.evaluation_only else config.training.total_steps)
        states.append(state)
        if store is None or found is None:
            continue
        exp_id = str(found.experiment_id)
        trained = runs.training_runs(store, exp_id, job.spec_hash)
        done = next((r for r in trained if r.complete), None)
        if done is not None:
            _adopt(state, done)
            state.eval_run = (
                runs.finished_evaluation_of(store, exp_id, state.run_id or "") if options.evaluate else None
            )
            if state.eval_run is not None or not options.evaluate:
                state.status = "skipped"
        elif trained:
            newest = trained[0]
            status = runs.display_status(newest)
            if status == RunStatus.RUNNING:
                live.append(
                    f"{job.name}: run {newest.run_id} (pid {newest.pid or '?'} on {newest.host or '?'})"
                )
            elif options.resume and status in RESUMABLE:
                state.job = replace(job, resume_run_id=newest.run_id)
                _adopt(state, newest)
    if live:
        raise InputError(
            "these jobs are being trained right now: "
            + "; ".join(live)
            + ". Fix: wait for them, or stop them first (a run whose process died shows as 'stale' in "
            f"prsa runs after {tags.STALE_AFTER_ENV} = {runs.stale_after_s():.0f} s and is then resumed)."
        )
    return states


def _adopt(state: JobState, run: TrainRun) -> None:
    state.run_id = run.run_id
    state.steps, state.last_sr = run.step, run.last_sr


def worker_env(store: Store, options: SweepOptions) -> tuple[tuple[str, str], ...]:
    """What a worker needs to log where the driver does: the tracking URI and the runs folder.

    The embedded store is one machine's folder, so its path is passed on. With a tracking
    server the runs folder (local checkpoints) is passed on only when set explicitly
    (``PRSA_RUNS_DIR``, e.g. a shared file system), else each node uses its own default.
    """
    from prsa_cli.tracking.store import RUNS_DIR_ENV, TRACKING_URI_ENV, is_embedded, runs_dir

    env = {TRACKING_URI_ENV: store.uri}
    if is_embedded(store.uri) or os.environ.get(RUNS_DIR_ENV) or options.backend == "local":
        env[RUNS_DIR_ENV] = str(runs_dir())
    return tuple(sorted(env.items()))


def run_sweep(
    spec: ExperimentSpec,
    options: SweepOptions,
    *,
    view: Callable[[SweepResult], contextlib.AbstractContextManager[Callable[[], None]]] | None = None,
    stop: threading.Event | None = None,
    force_stop: threading.Event | None = None,
) -> SweepResult:
    """Run every job of ``spec`` on the chosen backend; returns when all are over or stopped.

    ``view(result)`` is entered around the run and yields a refresh callback (the CLI's live
    table); ``stop`` (set by the CLI on Ctrl-C) asks the running jobs to checkpoint and stop
    and starts no more; ``force_stop`` kills them.
    """
    from prsa_cli.experiments.sweep.backends import open_backend
    from prsa_cli.experiments.training import prepare
    from prsa_cli.tracking.store import Store, sqlite_path, tracking_uri

    t0 = time.monotonic()
    stop = stop or threading.Event()
    force_stop = force_stop or threading.Event()
    cpus = check_options(spec, options)
    db = sqlite_path(tracking_uri())
    existing = Store.open(create=False) if db is None or db.exists() else None
    states = plan_jobs(existing, spec, options)
    todo = [s for s in states if s.status == "queued"]
    backend = open_backend(options, cpus, slots_needed=len(todo)) if todo else None
    result = SweepResult(spec.name, options.backend, backend.describe() if backend else "nothing to run")
    result.jobs = states
    try:
        store = Store.open(create=True)
        if backend is not None:
            backend.check_store(store.uri)
        plan = prepare(store, spec)  # the experiment and the parent runs, before any job starts
        env = worker_env(store, options)
        for s in states:
            s.job = replace(s.job, parent_id=plan.parents[s.job.configuration], env=env)
        if backend is not None:
            with view(result) if view is not None else contextlib.nullcontext(_no_refresh) as refresh:
                _drive(store, plan.experiment_id, backend, todo, options, stop, force_stop, refresh)
            result.interrupted = stop.is_set()
    finally:
        if backend is not None:
            backend.close()
    if todo:
        _tag_attempts(store, todo)
    result.wall_s = time.monotonic() - t0
    return result


def _no_refresh() -> None:
    """The view of a sweep run without one (tests, scripts)."""


def _drive(
    store: Store,
    experiment_id: str,
    backend: Backend,
    todo: list[JobState],
    options: SweepOptions,
    stop: threading.Event,
    force_stop: threading.Event,
    refresh: Callable[[], None],
) -> None:
    from prsa_cli.experiments.sweep.backends import Cancelled, Died, Finished

    queue = list(todo)
    running: dict[int, JobState] = {}
    next_ticket = 0
    stopping = killed = False
    last_progress = last_interrupt = 0.0
    while queue or running:
        if stop.is_set() and not stopping:
            stopping = True
            for s in queue:
                s.status = "cancelled"
            queue.clear()
            backend.interrupt()
            last_interrupt = time.monotonic()
        if stopping and running and time.monotonic() - last_interrupt > REINTERRUPT_EVERY_S:
            backend.interrupt()  # a job still setting up may have missed the first request
            last_interrupt = time.monotonic()
        if force_stop.is_set() and not killed:
            killed = True
            backend.kill()
        while queue and not stopping and len(running) < backend.slots:
            s = queue.pop(0)
            s.attempts += 1
            s.status, s.started_at = "running", time.time()
            running[next_ticket] = s
            backend.submit(next_ticket, s.job)
            next_ticket += 1
        for ticket, event in backend.wait(options.poll_s):
            s = running.pop(ticket)
            if isinstance(event, Finished):
                _finish(s, event.outcome)
            elif isinstance(event, Cancelled):
                _settle_from_store(store, experiment_id, s, RunStatus.KILLED, event.reason)
            elif isinstance(event, Died):
                retry = _after_death(store, experiment_id, s, event.reason, options.retries, stopping)
                if retry:
                    queue.insert(0, s)
        now = time.monotonic()
        if running and now - last_progress >= PROGRESS_EVERY_S:
            _progress(store, experiment_id, running.values())
            last_progress = now
        refresh()


def _after_death(
    store: Store, experiment_id: str, s: JobState, reason: str, retries: int, stopping: bool
) -> bool:
    """Settle a job whose worker died; True when it goes back in the queue (resuming its run)."""
    _bury(store, experiment_id, s, reason)
    done = runs.complete_training_run(store, experiment_id, s.job.spec_hash)
    if done is not None and not s.job.evaluate:
        _adopt(s, done)
        s.status = RunStatus.FINISHED
    elif s.attempts <= retries and not stopping:
        unfinished = runs.training_runs(store, experiment_id, s.job.spec_hash)
        s.job = replace(s.job, resume_run_id=unfinished[0].run_id if unfinished else None)
        s.status, s.message = "queued", f"retry {s.attempts}: {reason}"
        return True
    elif stopping:  # killed on request (a second Ctrl-C): resumable like a stopped job
        s.status, s.message = RunStatus.KILLED, reason
    else:
        s.status = RunStatus.FAILED
        s.message = f"worker died {s.attempts} time(s); last: {reason}"
    return False


def _finish(s: JobState, outcome: JobOutcome) -> None:
    s.status, s.message, s.wall_s = outcome.status, outcome.message, outcome.wall_s
    if outcome.run_id is not None:
        s.run_id = outcome.run_id
    if outcome.steps or outcome.status != RunStatus.KILLED:
        s.steps = outcome.steps
    s.last_sr = outcome.last_sr if outcome.last_sr is not None else s.last_sr
    s.eval_run = outcome.eval_run


def _settle_from_store(store: Store, experiment_id: str, s: JobState, status: Outcome, reason: str) -> None:
    """A job whose result did not come back: its status is what its newest run says."""
    trained = runs.training_runs(store, experiment_id, s.job.spec_hash)
    if trained:
        _adopt(s, trained[0])
        status = RunStatus.FINISHED if trained[0].complete else status
    s.status, s.message = status, reason


def _bury(store: Store, experiment_id: str, s: JobState, reason: str) -> None:
    """Mark the RUNNING run(s) of a dead attempt FAILED, so it can be resumed at once.

    Only runs of this attempt are touched: the one it resumed, or those created since it started
    (the driver refused to start a job that had a live run).
    """
    for run in runs.training_runs(store, experiment_id, s.job.spec_hash):
        if run.status == RunStatus.RUNNING and runs.belongs_to_attempt(
            run, s.job.resume_run_id, s.started_at
        ):
            writes.mark_worker_died(store, run.run_id, reason)


def _progress(store: Store, experiment_id: str, running: Iterable[JobState]) -> None:
    """Each running job's step and last SR, from the tags its run's logger refreshes."""
    jobs = {s.job.spec_hash: s for s in running}
    try:
        found = runs.running_training_runs(store, experiment_id)
    except Exception:  # a busy store: the view is refreshed next time
        return
    for run in found:
        s = jobs.get(run.spec_hash)
        if s is None:
            continue
        if runs.belongs_to_attempt(run, s.job.resume_run_id, s.started_at):
            _adopt(s, run)
            jobs.pop(s.job.spec_hash)


def _tag_attempts(store: Store, states: Sequence[JobState]) -> None:
    for s in states:
        if s.run_id and s.attempts:
            with contextlib.suppress(Exception):  # a note only
                writes.set_tags(store, s.run_id, {tags.SWEEP_ATTEMPTS: str(s.attempts)})
