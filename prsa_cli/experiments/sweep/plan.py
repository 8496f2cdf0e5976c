"""Planning a sweep, read-only: the experiments it spans, one job per (configuration, seed)
classified from the tracking store, what each job waits for and what it is expected to cost.

One pool may span several experiments (``prsa sweep SPEC --exp A --exp B``, ``--all``). A job
whose spec hash an earlier experiment of the sweep already holds is that experiment's job (fig7's
runs are table3's: same MLflow experiment, same resolved spec), so it is planned once. A job of a
``policy_from`` configuration waits for the job of its source configuration at the same seed when
the sweep holds one; its expected cost is in :mod:`.schedule`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from prsa_cli.errors import InputError
from prsa_cli.experiments.sweep.jobs import Job, SweepOptions, machine_cpus
from prsa_cli.experiments.sweep.schedule import NOTHING, Expected, History, expected
from prsa_cli.tracking import runs, tags
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.tags import RESUMABLE, RunStatus

if TYPE_CHECKING:
    from prsa_cli.experiments.spec import ExperimentSpec, RunSpec
    from prsa_cli.tracking.store import Store


JobStatus = Literal[
    "queued", "running", "cancelled", RunStatus.FINISHED, "skipped", RunStatus.KILLED, RunStatus.FAILED
]
"""A job's one status: queued → running → an :data:`Outcome` (FINISHED, skipped, KILLED, FAILED),
or cancelled (a queued job that a stop kept from starting)."""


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
    experiment: str = ""  # the spec's experiment that planned it
    experiment_id: str = ""  # its MLflow experiment, known once the sweep has prepared it
    run_spec: RunSpec | None = field(default=None, repr=False, compare=False)
    trained: bool = False  # a complete training run exists (with --eval: only evaluated)
    waits_for: tuple[str, ...] = ()  # spec hashes of the sweep's jobs it takes its policy from
    expected: Expected = NOTHING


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


# =========================================================================== the experiments
def load_experiments(
    path: Path,
    names: Sequence[str] | None,
    *,
    every: bool = False,
    overrides: Sequence[str] = (),
    seeds: Sequence[int] | None = None,
    configurations: Sequence[str] | None = None,
) -> list[ExperimentSpec]:
    """Resolve and validate every experiment of the sweep before anything runs.

    ``names`` (or, with ``every``, every experiment of the file) in order; ``configurations``
    keeps those configurations in each experiment that has them (a name none has is an error).
    Every problem of every experiment is reported at once (an :class:`InputError`, exit 2).
    """
    from prsa_cli.experiments.spec import experiment_names, load_experiment

    if every and names:
        raise InputError("--all sweeps every experiment of the file: give --all or --exp, not both.")
    chosen: list[str | None] = [*(experiment_names(path) if every else names or ())]
    chosen = chosen or [None]  # the file's one experiment
    if len(chosen) == 1:  # one experiment: exactly what `prsa train` resolves
        return [
            load_experiment(path, chosen[0], overrides=overrides, seeds=seeds, configurations=configurations)
        ]
    specs, problems = [], []
    for name in dict.fromkeys(chosen):
        try:
            spec = load_experiment(path, name, overrides=overrides, seeds=seeds)
        except InputError as exc:
            problems.append(exc.message)
            continue
        if configurations:
            keep = [c.name for c in spec.configurations if c.name in configurations]
            if not keep:
                continue
            spec = load_experiment(path, name, overrides=overrides, seeds=seeds, configurations=keep)
        specs.append(spec)
    if problems:
        raise InputError("\n".join(problems))
    known = {c.name for s in specs for c in s.configurations}
    unknown = [c for c in configurations or [] if c not in known]
    if unknown:
        raise InputError(f"no experiment of the sweep has a configuration named {', '.join(unknown)}.")
    return specs


# =========================================================================== the jobs
def plan_jobs(store: Store | None, spec: ExperimentSpec, options: SweepOptions) -> list[JobState]:
    """One job per (configuration, seed) of one experiment, classified from the store (read-only).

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
        total = 0 if config.evaluation_only else config.training.total_steps
        state = JobState(job, total, experiment=spec.name, run_spec=run_spec)
        states.append(state)
        if store is None or found is None:
            continue
        exp_id = str(found.experiment_id)
        trained = runs.training_runs(store, exp_id, job.spec_hash)
        done = next((r for r in trained if r.complete), None)
        if done is not None:
            adopt(state, done)
            state.trained = True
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
                adopt(state, newest)
    if live:
        raise InputError(
            "these jobs are being trained right now: "
            + "; ".join(live)
            + ". Fix: wait for them, or stop them first (a run whose process died shows as 'stale' in "
            f"prsa runs after {tags.STALE_AFTER_ENV} = {runs.stale_after_s():.0f} s and is then resumed)."
        )
    return states


def adopt(state: JobState, run: TrainRun) -> None:
    state.run_id = run.run_id
    state.steps, state.last_sr = run.step, run.last_sr


def plan_sweep(store: Store | None, specs: Sequence[ExperimentSpec], options: SweepOptions) -> list[JobState]:
    """Every job of every experiment, once each, with what it waits for and its expected cost.

    With several experiments a job is named ``EXPERIMENT/CONFIGURATION sSEED``.
    """
    states: list[JobState] = []
    seen: set[str] = set()
    for spec in specs:
        for state in plan_jobs(store, spec, options):
            if state.job.spec_hash in seen:  # an earlier experiment's job (same MLflow experiment and spec)
                continue
            seen.add(state.job.spec_hash)
            if len(specs) > 1:
                state.job = replace(state.job, name=f"{spec.name}/{state.job.name}")
            states.append(state)
    _link_policy_sources(states)
    history = cost_history(store, sorted({_run_spec(s).experiment for s in states})) if store else {}
    for s in states:
        run_spec = _run_spec(s)
        done = s.steps / s.total_steps if s.total_steps and s.job.resume_run_id else 0.0
        s.expected = expected(
            run_spec.configuration,
            history.get(run_spec.config_hash),
            train_left=0.0 if s.trained else 1.0 - done,
            evaluate=options.evaluate,
        )
    return states


def _run_spec(state: JobState) -> RunSpec:
    assert state.run_spec is not None, "plan_jobs gives every job its run spec"
    return state.run_spec


def _link_policy_sources(states: Sequence[JobState]) -> None:
    """A ``policy_from = "EXP/CONFIG"`` job waits for the sweep's job of EXP/CONFIG at its seed."""
    by_key: dict[tuple[str, str, int], list[str]] = {}
    for s in states:
        run_spec = _run_spec(s)
        by_key.setdefault((run_spec.experiment, s.job.configuration, s.job.seed), []).append(s.job.spec_hash)
    for s in states:
        source = _run_spec(s).configuration.policy_from
        if source is not None:
            experiment, configuration = source.split("/")
            s.waits_for = tuple(by_key.get((experiment, configuration, s.job.seed), ()))


def cost_history(store: Store, experiments: Sequence[str]) -> dict[str, History]:
    """The recorded wall times of the finished training runs of these MLflow experiments, and of
    the evaluations of those runs, by config hash."""
    found = [e for e in experiments if store.experiment(e) is not None]
    if not found:
        return {}
    history: dict[str, History] = {}
    config_of: dict[str, str] = {}
    for run in runs.train_runs(store, found):
        config_hash = run.tags.get(tags.CONFIG_HASH, "")
        if run.finished and run.duration_s is not None and config_hash:
            history.setdefault(config_hash, History()).train_s.append(run.duration_s)
            config_of[run.run_id] = config_hash
    for ev in runs.eval_runs(store, found):
        config_hash = config_of.get(ev.source_run, "")
        if ev.finished and ev.duration_s is not None and config_hash:
            history[config_hash].eval_s.append(ev.duration_s)
    return history
