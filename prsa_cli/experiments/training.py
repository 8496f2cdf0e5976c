"""Training runs, tracked in MLflow: ``prsa train`` (and the loop ``prsa resume`` re-enters).

One call of :func:`train_experiment` does, in order:

1. open the store (a fresh SQLite file is created under a lock) and :func:`prepare` the
   MLflow experiment and one parent run per configuration -- all before any training
   starts, so parallel workers (``prsa sweep``) never race on a fresh store;
2. for each (configuration, seed): skip it if a complete run with the same spec hash
   exists (unless ``force``), else :func:`train_run` -- a child run that logs the
   resolved spec (flattened params, ``spec.toml`` and ``spec.json``), the spec hash,
   git commit and dirty flag, package versions, seed and thread count, then trains
   with the :class:`~prsa_cli.agents.trainer.Trainer`.

Metrics go through :class:`~prsa_cli.tracking.logger.RunLogger` (batched, from a
background thread). Checkpoints with the replay buffer stay local under
``runs/local/<run id>/checkpoints``; the policy alone (no buffer) is uploaded as an
artifact at the milestones (``model/step_<N>.pt``) and at the end (``model/final.pt``).

SIGINT/SIGTERM set the trainer's stop flag: it writes a checkpoint, the run is marked
KILLED, and ``prsa resume --run ID`` continues it. A process killed outright leaves
the run RUNNING; ``prsa runs`` shows it as "stale" and it resumes the same way.
"""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from prsa_cli.errors import PrsaError
from prsa_cli.evaluation.episodes import make_env
from prsa_cli.experiments.policy_reuse import policy_source, reuse_policy
from prsa_cli.experiments.run_result import SKIPPED, RunResult
from prsa_cli.experiments.spec import ConfigurationSpec, ExperimentSpec, ReportSpec, RunSpec, to_toml
from prsa_cli.experiments.train_tracker import Tracker, TrainingProgress, stop_on_signals
from prsa_cli.tracking import runs, tags, writes
from prsa_cli.tracking.store import Store, local_dir, store_lock
from prsa_cli.tracking.tags import MODEL_ARTIFACT, Mode, RunStatus

if TYPE_CHECKING:
    from rich.console import Console

    from prsa_cli.agents.trainer import Trainer
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.geometry import WorldSpec


@dataclass(frozen=True)
class Plan:
    """The MLflow experiment of a spec and the parent run of each configuration."""

    experiment_id: str
    parents: dict[str, str]


# =========================================================================== preparation
def prepare(store: Store, spec: ExperimentSpec) -> Plan:
    """Create (or find) the MLflow experiment and one parent run per configuration.

    A parent run is reused when one with the same configuration hash exists, so seeds
    added later land under the same parent.
    """
    exp_id = store.ensure_experiment(spec.tracking_name)
    parents: dict[str, str] = {}
    with store_lock(store.uri):  # two trainings starting at once must not both create a parent
        for index, config in enumerate(spec.configurations):
            parents[config.name] = _parent_run(store, exp_id, spec, index)
    return Plan(exp_id, parents)


def _parent_run(store: Store, exp_id: str, spec: ExperimentSpec, index: int) -> str:
    """The parent run of configuration ``index``: found by its configuration hash, else created."""
    config = spec.configurations[index]
    run_spec = RunSpec(experiment=spec.tracking_name, seed=spec.seeds[0], configuration=config)
    found = runs.config_run(store, exp_id, run_spec.config_hash)
    if found is not None:
        return found
    new = writes.NewConfigRun(
        experiment=spec.tracking_name,
        configuration=config.name,
        config_hash=run_spec.config_hash,
        algorithm=config.algorithm.kind,
        label=config.display,
        config_index=spec.position(config.name),
        report_json=spec.report.model_dump_json(),
        description=spec.description,
        configuration_doc=config.model_dump(mode="json"),
    )
    return writes.create_config_run(store, exp_id, new)


def _mode(config: ConfigurationSpec) -> Mode:
    if config.evaluation_only:
        return Mode.EVALUATION_ONLY
    return Mode.REUSED if config.policy_from else Mode.TRAINED


def new_train_run(
    run_spec: RunSpec, *, parent_id: str, report: ReportSpec, config_index: int
) -> writes.NewTrainRun:
    """What the tracking store records of one (configuration, seed) before it trains."""
    config = run_spec.configuration
    return writes.NewTrainRun(
        parent=parent_id,
        experiment=run_spec.experiment,
        configuration=config.name,
        seed=run_spec.seed,
        spec_hash=run_spec.spec_hash,
        config_hash=run_spec.config_hash,
        algorithm=config.algorithm.kind,
        mode=_mode(config),
        label=config.display,
        config_index=config_index,
        report_json=report.model_dump_json(),
        eval_envs=[s.label for s in config.evaluation.envs],
        threads=config.threads,
        variant=config.evaluation.variant,
        spec_doc=run_spec.model_dump(mode="json"),
        spec_toml=to_toml(run_spec),
        spec_json=run_spec.model_dump_json(indent=1),
    )


# =========================================================================== train
def train_experiment(
    spec: ExperimentSpec, *, force: bool = False, console: Console | None = None
) -> list[RunResult]:
    """Train every run of ``spec`` in this process, one after another."""
    store = Store.open(create=True)
    plan = prepare(store, spec)
    results: list[RunResult] = []
    for run_spec in spec.runs():
        name = run_spec.configuration.name
        done = None if force else runs.complete_training_run(store, plan.experiment_id, run_spec.spec_hash)
        if done is not None:
            if console is not None:
                console.print(
                    f"{run_spec.configuration.display} seed {run_spec.seed}: already trained as run "
                    f"{done.run_id} (same spec hash); skipped. Use --force to train again.",
                    highlight=False,
                )
            results.append(RunResult(done.run_id, name, run_spec.seed, SKIPPED, done.step))
            continue
        result = train_run(
            store,
            run_spec,
            parent_id=plan.parents[name],
            report=spec.report,
            config_index=spec.position(name),
            console=console,
        )
        results.append(result)
        if result.status == RunStatus.KILLED:
            break
    return results


def create_train_run(
    store: Store, run_spec: RunSpec, *, parent_id: str, report: ReportSpec, config_index: int
) -> str:
    """Create the child run of one seed and log everything known before training starts."""
    new = new_train_run(run_spec, parent_id=parent_id, report=report, config_index=config_index)
    return writes.create_train_run(store, new)


def train_run(
    store: Store,
    run_spec: RunSpec,
    *,
    parent_id: str,
    report: ReportSpec,
    config_index: int,
    console: Console | None = None,
) -> RunResult:
    """Create the run of one (configuration, seed) and train it (or record it, for a planner,
    or take its policy from another run, for a ``policy_from`` configuration)."""
    config = run_spec.configuration

    def create() -> str:
        return create_train_run(
            store, run_spec, parent_id=parent_id, report=report, config_index=config_index
        )

    if config.policy_from is not None:
        source = policy_source(store, run_spec)  # before the run exists: a missing source creates nothing
        return reuse_policy(store, create(), run_spec, source, console)
    run_id = create()
    if config.evaluation_only:
        writes.finish(store, run_id, RunStatus.FINISHED)
        if console is not None:
            console.print(
                f"{config.display} seed {run_spec.seed}: evaluation-only run {run_id} recorded "
                f"({config.algorithm.kind} needs no training).",
                highlight=False,
            )
        return RunResult(run_id, config.name, run_spec.seed, RunStatus.FINISHED, 0)
    return train_loop(store, run_id, run_spec, checkpoint=None, console=console)


# =========================================================================== the loop
def _training_world(config: ConfigurationSpec) -> WorldSpec:
    from prsa_cli.simulator.catalog import load_world

    return load_world(config.env.world.ref)


def _finish_training(tracker: Tracker, steps: int) -> None:
    """The curve ends at the final policy, which is uploaded last: its presence marks completion."""
    if tracker.last_eval_step != steps and tracker.training.eval_every:
        tracker.evaluate(steps)
    tracker.upload_model(MODEL_ARTIFACT)


def _make_trainer(
    env: MaplessNavEnv, run_id: str, run_spec: RunSpec, tracker: Tracker, stop: threading.Event
) -> Trainer:
    from prsa_cli.agents.trainer import Trainer

    training = run_spec.configuration.training
    return Trainer(
        env,
        run_spec.configuration.learner,
        seed=run_spec.seed,
        total_steps=training.total_steps,
        checkpoint_dir=local_dir(run_id) / "checkpoints",
        checkpoint_every=training.checkpoint_every,
        keep_last_k=training.keep_checkpoints,
        callbacks=[tracker],
        spec_hash=run_spec.spec_hash,
        stop_event=stop,
    )


def train_loop(
    store: Store, run_id: str, run_spec: RunSpec, *, checkpoint: Path | None, console: Console | None
) -> RunResult:
    """Train run ``run_id`` to its step budget (from ``checkpoint`` when resuming) and end it."""
    config = run_spec.configuration
    training = config.training
    logger = writes.run_logger(store, run_id)
    stop = threading.Event()
    status: Literal[RunStatus.FINISHED, RunStatus.KILLED, RunStatus.FAILED] = RunStatus.FAILED
    steps = 0
    tracker: Tracker | None = None
    progress: TrainingProgress | None = None
    try:
        with stop_on_signals(stop) as received:
            env = make_env(config, _training_world(config), seed=run_spec.seed)
            progress = TrainingProgress(console, f"{config.display} s{run_spec.seed}", training.total_steps)
            tracker = Tracker(store, run_id, run_spec, logger, progress)
            trainer = _make_trainer(env, run_id, run_spec, tracker, stop)
            if checkpoint is not None:
                trainer.load_checkpoint(checkpoint)
            tracker.attach(trainer)
            progress.update(trainer.global_step)
            result = trainer.run()
            steps = result.global_step
            progress.update(steps)
            if result.status == "interrupted":
                status = RunStatus.KILLED
                stopped_by = ",".join(signal.Signals(s).name for s in received) or "stop"
                logger.set_tags({tags.STOPPED_BY: stopped_by})
            else:
                _finish_training(tracker, steps)
                status = RunStatus.FINISHED
    except PrsaError as exc:
        logger.set_tags({tags.ERROR: exc.message[: writes.TAG_VALUE_LIMIT]})
        raise
    finally:
        if progress is not None:
            progress.stop()
        if tracker is not None:
            tracker.close()
        logger.set_tags({tags.STEP: str(steps)} if steps else {})
        errors = logger.close()
        writes.finish(store, run_id, status)
        if errors and console is not None:
            console.print(f"warning: {len(errors)} metric batch(es) could not be written: {errors[0]}")
    if console is not None:
        console.print(
            f"{config.display} seed {run_spec.seed}: run {run_id} {status} at step {steps:,}", highlight=False
        )
    return RunResult(run_id, config.name, run_spec.seed, status, steps, tracker.last_sr if tracker else None)
