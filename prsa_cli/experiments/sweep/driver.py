"""``prsa sweep``: every (configuration, seed) of one or several experiments as background jobs.

The driver (this module) does, in order:

1. plan (:mod:`.plan`, read-only): classify each job from the tracking store: *finished*
   (skipped; with ``evaluate``, evaluated if it has no evaluation yet), *unfinished* (resumed
   from its checkpoint with ``resume``, else trained afresh, as ``prsa train`` would), or *live*
   (a RUNNING run whose process is alive: the sweep refuses to start a second copy); and order
   the queue (:mod:`.schedule`: longest expected first, a ``policy_from`` job after its source);
2. open the backend (:mod:`prsa_cli.experiments.sweep.backends`: a local pool of
   spawned processes, or a Ray cluster);
3. create the MLflow experiment and one parent run per configuration with
   :func:`~prsa_cli.experiments.training.prepare`, before any job starts, so parallel
   workers never race on a fresh store;
4. keep at most ``max_parallel`` jobs running, each free slot taking the first job of the
   queue whose policy source is done (a job whose source failed is not run); show one live
   view (queued, running, done, failed; each job's step and last evaluation SR, read from the
   runs' tags), and end with a summary.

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
from typing import TYPE_CHECKING

from prsa_cli.experiments.sweep.jobs import JobOutcome, SweepOptions
from prsa_cli.experiments.sweep.plan import JobState, adopt, check_options, plan_sweep
from prsa_cli.experiments.sweep.schedule import Schedule, dispatch_order, first_ready, simulate
from prsa_cli.tracking import runs, tags, writes
from prsa_cli.tracking.tags import RunStatus

if TYPE_CHECKING:
    from prsa_cli.experiments.run_result import Outcome
    from prsa_cli.experiments.spec import ExperimentSpec
    from prsa_cli.experiments.sweep.backends import Backend
    from prsa_cli.tracking.store import Store


PROGRESS_EVERY_S = 2.0  # [s] between reads of the runs' progress tags (the runs' logger writes every 2 s)
REINTERRUPT_EVERY_S = 5.0  # [s] a stop request is repeated while a job has not stopped


# =========================================================================== the driver
@dataclass
class SweepResult:
    experiment: str
    backend: str
    description: str
    jobs: list[JobState] = field(default_factory=list)
    interrupted: bool = False
    wall_s: float = 0.0
    experiments: list[str] = field(default_factory=list)
    queue: list[JobState] = field(default_factory=list)  # the jobs to run, in the order they are taken
    slots: int = 0  # jobs at once
    expected_makespan_s: float = 0.0  # [s] the list schedule of the queue's expected times on the slots
    spec_order_makespan_s: float = 0.0  # [s] the same in spec order

    @property
    def failed(self) -> list[JobState]:
        return [j for j in self.jobs if j.status == RunStatus.FAILED]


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
    spec: ExperimentSpec | Sequence[ExperimentSpec],
    options: SweepOptions,
    *,
    view: Callable[[SweepResult], contextlib.AbstractContextManager[Callable[[], None]]] | None = None,
    on_plan: Callable[[SweepResult], None] | None = None,
    stop: threading.Event | None = None,
    force_stop: threading.Event | None = None,
) -> SweepResult:
    """Run every job of ``spec`` (one experiment, or several in one pool) on the chosen backend;
    returns when all are over or stopped.

    ``on_plan(result)`` is called once the jobs are planned and ordered, before anything is
    created (the CLI prints the plan); ``view(result)`` is entered around the run and yields a
    refresh callback (the CLI's live table); ``stop`` (set by the CLI on Ctrl-C) asks the running
    jobs to checkpoint and stop and starts no more; ``force_stop`` kills them.
    """
    from prsa_cli.experiments.sweep.backends import open_backend
    from prsa_cli.experiments.training import prepare
    from prsa_cli.tracking.store import Store

    t0 = time.monotonic()
    stop = stop or threading.Event()
    force_stop = force_stop or threading.Event()
    specs = [spec] if not isinstance(spec, Sequence) else list(spec)
    result, cpus = plan(specs, options)
    todo = result.queue
    backend = open_backend(options, cpus, slots_needed=len(todo)) if todo else None
    if backend is not None:
        result.description = backend.describe()
        expect_makespan(result, backend.slots)
    if on_plan is not None:
        on_plan(result)
    try:
        store = Store.open(create=True)
        if backend is not None:
            backend.check_store(store.uri)
        # the experiments and their parent runs, before any job starts
        plans = {s.name: prepare(store, s) for s in specs}
        env = worker_env(store, options)
        for s in result.jobs:
            p = plans[s.experiment]
            s.experiment_id = p.experiment_id
            s.job = replace(s.job, parent_id=p.parents[s.job.configuration], env=env)
        if backend is not None:
            with view(result) if view is not None else contextlib.nullcontext(_no_refresh) as refresh:
                _drive(store, backend, result, options, stop, force_stop, refresh)
            result.interrupted = stop.is_set()
    finally:
        if backend is not None:
            backend.close()
    if todo:
        _tag_attempts(store, todo)
    result.wall_s = time.monotonic() - t0
    return result


def plan(specs: Sequence[ExperimentSpec], options: SweepOptions) -> tuple[SweepResult, int]:
    """Validate the options, plan and order the jobs (read-only); also returns the CPUs per job."""
    from prsa_cli.tracking.store import Store, sqlite_path, tracking_uri

    cpus = max(check_options(s, options) for s in specs)
    db = sqlite_path(tracking_uri())
    existing = Store.open(create=False) if db is None or db.exists() else None
    states = plan_sweep(existing, specs, options)
    queued = [s for s in states if s.status == "queued"]
    names = [s.name for s in specs]
    title = " + ".join(names) if len(names) <= 3 else f"{len(names)} experiments"
    result = SweepResult(title, options.backend, "nothing to run", states, experiments=names)
    result.queue = dispatch_order(queued, lambda s: s.expected.seconds, options.order)
    return result, cpus


def expect_makespan(result: SweepResult, slots: int) -> None:
    """The expected makespan of the queue on ``slots`` (and of the spec order, for comparison)."""
    result.slots = slots
    result.expected_makespan_s = _simulate(result.queue, slots).makespan
    spec_order = [s for s in result.jobs if s.status == "queued"]
    result.spec_order_makespan_s = _simulate(spec_order, slots).makespan


def _simulate(queue: Sequence[JobState], slots: int) -> Schedule:
    index = {s.job.spec_hash: i for i, s in enumerate(queue)}
    waits = [[index[h] for h in s.waits_for if h in index] for s in queue]
    return simulate([s.expected.seconds for s in queue], waits, slots)


def _no_refresh() -> None:
    """The view of a sweep run without one (tests, scripts)."""


def _drive(
    store: Store,
    backend: Backend,
    result: SweepResult,
    options: SweepOptions,
    stop: threading.Event,
    force_stop: threading.Event,
    refresh: Callable[[], None],
) -> None:
    from prsa_cli.experiments.sweep.backends import Cancelled, Died, Finished

    queue = list(result.queue)
    by_hash = {s.job.spec_hash: s for s in result.jobs}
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
        while not stopping and len(running) < backend.slots:
            taken = _take_ready(store, queue, by_hash, bool(running))
            if taken is None:
                break
            taken.attempts += 1
            taken.status, taken.started_at = "running", time.time()
            running[next_ticket] = taken
            backend.submit(next_ticket, taken.job)
            next_ticket += 1
        for ticket, event in backend.wait(options.poll_s):
            s = running.pop(ticket)
            if isinstance(event, Finished):
                _finish(s, event.outcome)
            elif isinstance(event, Cancelled):
                _settle_from_store(store, s, RunStatus.KILLED, event.reason)
            elif isinstance(event, Died) and _after_death(store, s, event.reason, options.retries, stopping):
                queue.insert(0, s)  # its retry resumes its run, first
        now = time.monotonic()
        if running and now - last_progress >= PROGRESS_EVERY_S:
            _progress(store, running.values())
            last_progress = now
        refresh()


def _take_ready(
    store: Store, queue: list[JobState], by_hash: dict[str, JobState], others_running: bool
) -> JobState | None:
    """Take the first job of ``queue`` whose policy sources are done; a job whose source ended
    without a policy is settled as FAILED, unrun. None: no job can start now."""
    verdicts = {id(s): _sources_done(store, s, by_hash) for s in queue}
    for s in [s for s in queue if verdicts[id(s)] is None]:
        queue.remove(s)
        sources = ", ".join(by_hash[h].job.name for h in s.waits_for)
        s.status, s.message = RunStatus.FAILED, f"not run: its policy source {sources} did not finish"
    pick = first_ready(queue, lambda s: bool(verdicts[id(s)]))
    if pick is not None:
        return queue.pop(pick)
    if others_running or not queue:
        return None
    raise AssertionError(f"sweep: {len(queue)} job(s) wait for jobs that never run")  # a planning bug


def _sources_done(store: Store, s: JobState, by_hash: dict[str, JobState]) -> bool | None:
    """Whether the jobs ``s`` takes its policy from are done: True, False (still to come) or None
    (one ended without a complete training run: ``s`` cannot run)."""
    for h in s.waits_for:
        source = by_hash[h]
        if source.status in (RunStatus.FINISHED, "skipped"):
            continue
        if source.status in ("queued", "running"):
            return False
        # FAILED, KILLED, cancelled: its training may still have finished (an evaluation failed)
        if runs.complete_training_run(store, source.experiment_id, h) is None:
            return None
    return True


def _after_death(store: Store, s: JobState, reason: str, retries: int, stopping: bool) -> bool:
    """Settle a job whose worker died; True when it goes back in the queue (resuming its run)."""
    experiment_id = s.experiment_id
    _bury(store, s, reason)
    done = runs.complete_training_run(store, experiment_id, s.job.spec_hash)
    if done is not None and not s.job.evaluate:
        adopt(s, done)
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


def _settle_from_store(store: Store, s: JobState, status: Outcome, reason: str) -> None:
    """A job whose result did not come back: its status is what its newest run says."""
    trained = runs.training_runs(store, s.experiment_id, s.job.spec_hash)
    if trained:
        adopt(s, trained[0])
        status = RunStatus.FINISHED if trained[0].complete else status
    s.status, s.message = status, reason


def _bury(store: Store, s: JobState, reason: str) -> None:
    """Mark the RUNNING run(s) of a dead attempt FAILED, so it can be resumed at once.

    Only runs of this attempt are touched: the one it resumed, or those created since it started
    (the driver refused to start a job that had a live run).
    """
    for run in runs.training_runs(store, s.experiment_id, s.job.spec_hash):
        if run.status == RunStatus.RUNNING and runs.belongs_to_attempt(
            run, s.job.resume_run_id, s.started_at
        ):
            writes.mark_worker_died(store, run.run_id, reason)


def _progress(store: Store, running: Iterable[JobState]) -> None:
    """Each running job's step and last SR, from the tags its run's logger refreshes."""
    jobs = {s.job.spec_hash: s for s in running}
    for experiment_id in sorted({s.experiment_id for s in jobs.values()}):
        try:
            found = runs.running_training_runs(store, experiment_id)
        except Exception:  # a busy store: the view is refreshed next time
            return
        for run in found:
            s = jobs.get(run.spec_hash)
            if s is None:
                continue
            if runs.belongs_to_attempt(run, s.job.resume_run_id, s.started_at):
                adopt(s, run)
                jobs.pop(s.job.spec_hash)


def _tag_attempts(store: Store, states: Sequence[JobState]) -> None:
    for s in states:
        if s.run_id and s.attempts:
            with contextlib.suppress(Exception):  # a note only
                writes.set_tags(store, s.run_id, {tags.SWEEP_ATTEMPTS: str(s.attempts)})
