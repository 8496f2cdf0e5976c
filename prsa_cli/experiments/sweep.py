"""``prsa sweep``: every (configuration, seed) of an experiment as a background job.

The driver (this module) does, in order:

1. classify each job from the tracking store, read-only: *finished* (skipped; with
   ``evaluate``, evaluated if it has no evaluation yet), *unfinished* (resumed from its
   checkpoint with ``resume``, else trained afresh, as ``prsa train`` would), or *live*
   (a RUNNING run whose process is alive: the sweep refuses to start a second copy);
2. open the backend (:mod:`prsa_cli.experiments.sweep_backends`: a local pool of
   spawned processes, or a Ray cluster);
3. create the MLflow experiment and one parent run per configuration with
   :func:`~prsa_cli.experiments.runner.prepare`, before any job starts, so parallel
   workers never race on a fresh store;
4. keep at most ``max_parallel`` jobs running, show one live view (queued, running,
   done, failed; each job's step and last evaluation SR, read from the runs' tags), and
   end with a summary.

Every job runs :func:`run_job` in a worker. It calls the same functions as ``prsa train``
and ``prsa resume`` (:func:`~prsa_cli.experiments.runner.train_run`,
:func:`~prsa_cli.experiments.runner.resume_run`) and, with ``evaluate``, the one of
``prsa eval`` (:func:`~prsa_cli.experiments.evaluation.evaluate_runs`); no training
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
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal

from prsa_cli.errors import CheckpointError, InputError, PrsaError
from prsa_cli.tracking import runs as tags

if TYPE_CHECKING:
    from mlflow.entities import Run
    from rich.console import Console, RenderableType

    from prsa_cli.experiments.runner import RunResult
    from prsa_cli.experiments.spec import ExperimentSpec, RunSpec
    from prsa_cli.experiments.sweep_backends import Backend
    from prsa_cli.tracking.store import Store

BackendName = Literal["local", "ray"]
JobStatus = Literal["FINISHED", "KILLED", "FAILED", "skipped"]
State = Literal["queued", "running", "done", "failed", "killed", "cancelled"]

PROGRESS_EVERY_S = 2.0  # [s] between reads of the runs' progress tags (the runs' logger writes every 2 s)
REINTERRUPT_EVERY_S = 5.0  # [s] a stop request is repeated while a job has not stopped


# =========================================================================== jobs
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
    status: JobStatus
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
        outcome = JobOutcome(job.name, "KILLED", None, 0, None, "stopped before training started")
    except PrsaError as exc:
        outcome = JobOutcome(job.name, "FAILED", None, 0, None, exc.message)
    except Exception as exc:  # a bug or a library failure: report it, the driver decides
        tail = "".join(traceback.format_exception(exc)[-3:]).strip()
        outcome = JobOutcome(job.name, "FAILED", None, 0, None, f"{type(exc).__name__}: {exc}\n{tail}")
    return replace(outcome, wall_s=time.monotonic() - t0, host=hostname(), pid=os.getpid())


def _run_job(job: Job, should_stop: Callable[[], bool]) -> JobOutcome:
    from prsa_cli.experiments.spec import load_run_spec
    from prsa_cli.tracking.store import Store

    store = Store.open(create=False)
    run_spec = load_run_spec(job.run_spec_json, f"sweep job {job.name}")
    if run_spec.spec_hash != job.spec_hash:
        raise InputError(f"sweep job {job.name}: its spec does not match its spec hash (prsa version skew?).")
    experiment_id = store.ensure_experiment(run_spec.experiment)
    done = tags.complete_training_run(store, experiment_id, job.spec_hash)
    result: RunResult
    if done is not None:  # finished by an earlier attempt whose worker died before reporting
        result = _result_of(done, job, "skipped")
    elif should_stop():
        return JobOutcome(job.name, "KILLED", job.resume_run_id, 0, None, "stopped before training started")
    elif job.resume_run_id is not None:
        result = _resume_or_retrain(store, job, run_spec)
    else:
        result = _train(store, job, run_spec)
    eval_run: str | None = None
    if job.evaluate and result.status in ("FINISHED", "skipped"):
        eval_run = evaluation_of(store, experiment_id, result.run_id)
        if eval_run is None:
            from prsa_cli.experiments.evaluation import evaluate_runs

            eval_run = evaluate_runs(run_ids=[result.run_id], experiment=None)[0].eval_run
    status: JobStatus = result.status  # type: ignore[assignment]
    return JobOutcome(job.name, status, result.run_id, result.steps, result.last_sr, "", eval_run)


def _train(store: Store, job: Job, run_spec: RunSpec) -> RunResult:
    from prsa_cli.experiments import runner
    from prsa_cli.experiments.spec import ReportSpec

    report = ReportSpec.model_validate_json(job.report_json)
    return runner.train_run(
        store, run_spec, parent_id=job.parent_id, report=report, config_index=job.config_index
    )


def _resume_or_retrain(store: Store, job: Job, run_spec: RunSpec) -> RunResult:
    """``prsa resume`` of the job's run; a run with no usable checkpoint here is trained afresh.

    A checkpoint (with the replay buffer) stays on the machine that wrote it, so a retry that
    lands on another node, or a worker that died before its first checkpoint, starts over in
    a new run; the old run is left FAILED with a tag that says why.
    """
    from prsa_cli.experiments import runner

    assert job.resume_run_id is not None
    try:
        return runner.resume_run(job.resume_run_id)
    except CheckpointError as exc:
        reason = exc.message
    if store.client.get_run(job.resume_run_id).info.status != "FINISHED":
        store.client.set_terminated(job.resume_run_id, "FAILED")
    store.client.set_tag(
        job.resume_run_id, tags.SWEEP_SUPERSEDED, f"trained again in a new run: {reason}"[:5000]
    )
    return _train(store, job, run_spec)


def _result_of(run: Run, job: Job, status: str) -> RunResult:
    from prsa_cli.experiments.runner import RunResult

    progress = tags.run_progress(run)
    return RunResult(run.info.run_id, job.configuration, job.seed, status, progress.step, progress.last_sr)


# =========================================================================== store queries
def evaluation_of(store: Store, experiment_id: str, run_id: str) -> str | None:
    """The newest FINISHED ``prsa eval`` run of a training run, if any."""
    found = store.client.search_runs(
        [experiment_id],
        filter_string=f"tags.`{tags.SOURCE_RUN}` = '{run_id}' and tags.`{tags.RUN_TYPE}` = 'eval' "
        "and attributes.status = 'FINISHED'",
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    return str(found[0].info.run_id) if found else None


# =========================================================================== the driver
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
    poll_s: float = 1.0  # [s] the driver's wait between looks at the workers


@dataclass
class JobState:
    """The driver's view of one job."""

    job: Job
    total_steps: int
    state: State = "queued"
    attempts: int = 0
    run_id: str | None = None
    steps: int = 0
    last_sr: float | None = None
    status: str = ""  # FINISHED | KILLED | FAILED | skipped, once it is over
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
        return [j for j in self.jobs if j.status == "FAILED"]


def threads_of(spec: ExperimentSpec) -> int:
    """The torch threads of the experiment's most threaded configuration."""
    return max(int(getattr(c.algorithm, "threads", 1)) for c in spec.configurations)


def machine_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def check_options(spec: ExperimentSpec, options: SweepOptions) -> int:
    """Validate the options against the spec; returns the CPUs reserved per job."""
    threads = threads_of(spec)
    cpus = options.cpus_per_job or threads
    if cpus < threads:
        worst = max(spec.configurations, key=lambda c: int(getattr(c.algorithm, "threads", 1)))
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
    index = {c.name: i for i, c in enumerate(spec.configurations)}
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
            config_index=index[config.name],
            evaluate=options.evaluate,
        )
        state = JobState(job, 0 if config.evaluation_only else config.training.total_steps)
        states.append(state)
        if store is None or found is None:
            continue
        exp_id = str(found.experiment_id)
        runs = tags.training_runs(store, exp_id, job.spec_hash)
        done = next((r for r in runs if tags.is_complete(store, r)), None)
        if done is not None:
            _adopt(state, done)
            state.eval_run = evaluation_of(store, exp_id, state.run_id or "") if options.evaluate else None
            if state.eval_run is not None or not options.evaluate:
                state.state, state.status = "done", "skipped"
        elif runs:
            newest = runs[0]
            status = tags.display_status(newest)
            if status == "RUNNING":
                live.append(
                    f"{job.name}: run {newest.info.run_id} (pid {newest.data.tags.get(tags.PID, '?')} on "
                    f"{newest.data.tags.get(tags.HOST, '?')})"
                )
            elif options.resume and status in ("KILLED", "FAILED", "stale"):
                state.job = replace(job, resume_run_id=str(newest.info.run_id))
                _adopt(state, newest)
    if live:
        raise InputError(
            "these jobs are being trained right now: "
            + "; ".join(live)
            + ". Fix: wait for them, or stop them first (a run whose process died shows as 'stale' in "
            f"prsa runs after {tags.STALE_AFTER_ENV} = {tags.stale_after_s():.0f} s and is then resumed)."
        )
    return states


def _adopt(state: JobState, run: Run) -> None:
    progress = tags.run_progress(run)
    state.run_id = str(run.info.run_id)
    state.steps, state.last_sr = progress.step, progress.last_sr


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
    console: Console | None = None,
    stop: threading.Event | None = None,
    force_stop: threading.Event | None = None,
) -> SweepResult:
    """Run every job of ``spec`` on the chosen backend; returns when all are over or stopped.

    ``stop`` (set by the CLI on Ctrl-C) asks the running jobs to checkpoint and stop and
    starts no more; ``force_stop`` kills them.
    """
    from prsa_cli.experiments.runner import prepare
    from prsa_cli.experiments.sweep_backends import open_backend
    from prsa_cli.tracking.store import Store, sqlite_path, tracking_uri

    t0 = time.monotonic()
    stop = stop or threading.Event()
    force_stop = force_stop or threading.Event()
    cpus = check_options(spec, options)
    db = sqlite_path(tracking_uri())
    existing = Store.open(create=False) if db is None or db.exists() else None
    states = plan_jobs(existing, spec, options)
    todo = [s for s in states if s.state == "queued"]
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
            with _view(console, result) as refresh:
                _drive(store, plan.experiment_id, backend, todo, options, stop, force_stop, refresh)
            result.interrupted = stop.is_set()
    finally:
        if backend is not None:
            backend.close()
    if todo:
        _tag_attempts(store, todo)
    result.wall_s = time.monotonic() - t0
    return result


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
    from prsa_cli.experiments.sweep_backends import Cancelled, Died, Finished

    queue = list(todo)
    running: dict[int, JobState] = {}
    next_ticket = 0
    stopping = killed = False
    last_progress = last_interrupt = 0.0
    while queue or running:
        if stop.is_set() and not stopping:
            stopping = True
            for s in queue:
                s.state, s.status = "cancelled", s.status or ""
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
            s.state, s.started_at = "running", time.time()
            running[next_ticket] = s
            backend.submit(next_ticket, s.job)
            next_ticket += 1
        for ticket, event in backend.wait(options.poll_s):
            s = running.pop(ticket)
            if isinstance(event, Finished):
                _finish(s, event.outcome)
            elif isinstance(event, Cancelled):
                _settle_from_store(store, experiment_id, s, "KILLED", event.reason)
            elif isinstance(event, Died):
                _bury(store, experiment_id, s, event.reason)
                done = tags.complete_training_run(store, experiment_id, s.job.spec_hash)
                if done is not None and not s.job.evaluate:
                    _adopt(s, done)
                    s.state, s.status = "done", "FINISHED"
                elif s.attempts <= options.retries and not stopping:
                    unfinished = tags.training_runs(store, experiment_id, s.job.spec_hash)
                    resume_id = str(unfinished[0].info.run_id) if unfinished else None
                    s.job = replace(s.job, resume_run_id=resume_id)
                    s.state, s.message = "queued", f"retry {s.attempts}: {event.reason}"
                    queue.insert(0, s)
                elif stopping:  # killed on request (a second Ctrl-C): resumable like a stopped job
                    s.state, s.status, s.message = "killed", "KILLED", event.reason
                else:
                    s.state, s.status = "failed", "FAILED"
                    s.message = f"worker died {s.attempts} time(s); last: {event.reason}"
        now = time.monotonic()
        if running and now - last_progress >= PROGRESS_EVERY_S:
            _progress(store, experiment_id, running.values())
            last_progress = now
        refresh()


def _finish(s: JobState, outcome: JobOutcome) -> None:
    s.status, s.message, s.wall_s = outcome.status, outcome.message, outcome.wall_s
    if outcome.run_id is not None:
        s.run_id = outcome.run_id
    if outcome.steps or outcome.status != "KILLED":
        s.steps = outcome.steps
    s.last_sr = outcome.last_sr if outcome.last_sr is not None else s.last_sr
    s.eval_run = outcome.eval_run
    s.state = {"FINISHED": "done", "skipped": "done", "KILLED": "killed"}.get(outcome.status, "failed")  # type: ignore[assignment]


def _settle_from_store(store: Store, experiment_id: str, s: JobState, status: str, reason: str) -> None:
    """A job whose result did not come back: its state is what its newest run says."""
    runs = tags.training_runs(store, experiment_id, s.job.spec_hash)
    if runs:
        _adopt(s, runs[0])
        status = "FINISHED" if tags.is_complete(store, runs[0]) else status
    s.status, s.message = status, reason
    s.state = "done" if status == "FINISHED" else "killed"


def _bury(store: Store, experiment_id: str, s: JobState, reason: str) -> None:
    """Mark the RUNNING run(s) of a dead attempt FAILED, so it can be resumed at once.

    Only runs of this attempt are touched: the one it resumed, or those created since it started
    (the driver refused to start a job that had a live run).
    """
    from mlflow.entities import RunTag

    for run in tags.training_runs(store, experiment_id, s.job.spec_hash):
        if run.info.status == "RUNNING" and tags.belongs_to_attempt(run, s.job.resume_run_id, s.started_at):
            store.client.set_terminated(run.info.run_id, "FAILED")
            store.client.log_batch(run.info.run_id, tags=[RunTag(tags.SWEEP_WORKER_DIED, reason[:5000])])


def _progress(store: Store, experiment_id: str, running: Iterable[JobState]) -> None:
    """Each running job's step and last SR, from the tags its run's logger refreshes."""
    jobs = {s.job.spec_hash: s for s in running}
    try:
        found = store.client.search_runs(
            [experiment_id],
            filter_string=f"tags.`{tags.RUN_TYPE}` = 'train' and attributes.status = 'RUNNING'",
            order_by=["attributes.start_time DESC"],
            max_results=1000,
        )
    except Exception:  # a busy store: the view is refreshed next time
        return
    for run in found:
        s = jobs.get(run.data.tags.get(tags.SPEC_HASH, ""))
        if s is None:
            continue
        if tags.belongs_to_attempt(run, s.job.resume_run_id, s.started_at):
            _adopt(s, run)
            jobs.pop(s.job.spec_hash)


def _tag_attempts(store: Store, states: Sequence[JobState]) -> None:
    for s in states:
        if s.run_id and s.attempts:
            with contextlib.suppress(Exception):  # a note only
                store.client.set_tag(s.run_id, tags.SWEEP_ATTEMPTS, str(s.attempts))


# =========================================================================== output
def _counts(states: Sequence[JobState]) -> dict[str, int]:
    out = {"queued": 0, "running": 0, "done": 0, "failed": 0}
    for s in states:
        key = {"killed": "failed", "cancelled": "queued"}.get(s.state, s.state)
        out[key] += 1
    return out


def _sr(value: float | None) -> str:
    return "" if value is None else f"{value * 100:.0f}%"


def progress_table(result: SweepResult) -> RenderableType:
    """The live view: job counts in the title, one row per job."""
    from rich.table import Table

    c = _counts(result.jobs)
    table = Table(
        title=f"sweep {result.experiment} on {result.description}: {c['queued']} queued · "
        f"{c['running']} running · {c['done']} done · {c['failed']} failed"
    )
    for col in ("job", "state", "attempt", "steps", "last eval SR", "run id"):
        table.add_column(col)
    styles = {"running": "cyan", "done": "green", "failed": "red", "killed": "magenta"}
    for s in result.jobs:
        total = f"{s.steps:,} / {s.total_steps:,}" if s.total_steps else "eval only"
        table.add_row(
            s.job.name,
            f"[{styles.get(s.state, 'white')}]{s.state}[/]",
            str(s.attempts),
            total,
            _sr(s.last_sr),
            (s.run_id or "")[:12],
        )
    return table


@contextlib.contextmanager
def _view(console: Console | None, result: SweepResult) -> Iterator[Callable[[], None]]:
    """A live table on a terminal; otherwise one line per change of a job's state."""
    if console is not None and console.is_terminal:
        from rich.live import Live

        with Live(progress_table(result), console=console, refresh_per_second=2, transient=True) as live:
            yield lambda: live.update(progress_table(result))
        return
    seen = {id(s): (s.state, s.attempts) for s in result.jobs}

    def report() -> None:
        for s in result.jobs:
            now = (s.state, s.attempts)
            if seen[id(s)] == now:
                continue
            seen[id(s)] = now
            if console is not None:
                note = f" ({s.message.splitlines()[0]})" if s.message else ""
                console.print(
                    f"{s.job.name}: {s.state} (attempt {s.attempts}, step {s.steps:,}){note}", highlight=False
                )

    if console is not None:
        console.print(f"sweep {result.experiment} on {result.description}", highlight=False)
    yield report
    report()


def summary_table(result: SweepResult) -> RenderableType:
    """The table printed at the end of a sweep."""
    from rich.table import Table

    c = _counts(result.jobs)
    title = (
        f"sweep {result.experiment}: {c['done']} done, {c['failed']} failed"
        + (f", {c['queued']} not started" if c["queued"] else "")
        + f" in {result.wall_s:,.0f} s"
    )
    table = Table(title=title)
    for col in ("configuration", "seed", "status", "attempts", "steps", "last eval SR", "run id", "note"):
        table.add_column(col)
    if any(s.eval_run for s in result.jobs):
        table.add_column("eval run")
    styles = {"FINISHED": "green", "skipped": "green", "FAILED": "red", "KILLED": "magenta"}
    for s in result.jobs:
        status = s.status or ("not started" if s.state in ("queued", "cancelled") else s.state)
        row = [
            s.job.configuration,
            str(s.job.seed),
            f"[{styles.get(status, 'white')}]{status}[/]",
            str(s.attempts),
            f"{s.steps:,}",
            _sr(s.last_sr),
            s.run_id or "",
            (s.message.splitlines()[0] if s.message else "")[:80],
        ]
        if any(j.eval_run for j in result.jobs):
            row.append(s.eval_run or "")
        table.add_row(*row)
    return table
