"""Training runs, tracked in MLflow: ``prsa train`` and ``prsa resume``.

One call of :func:`train_experiment` does, in order:

1. open the store (a fresh SQLite file is created under a lock) and :func:`prepare` the
   MLflow experiment and one parent run per configuration -- all before any training
   starts, so parallel workers (``prsa sweep``) never race on a fresh store;
2. for each (configuration, seed): skip it if a FINISHED run with the same spec hash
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

import contextlib
import json
import math
import os
import signal
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from prsa_cli.errors import CheckpointError, InputError, NotFoundError, PrsaError
from prsa_cli.experiments.evaluation import (
    MODEL_ARTIFACT,
    fixed_tasks,
    load_scenario_world,
    make_env,
    run_tasks,
    summary_metrics,
)
from prsa_cli.experiments.spec import ExperimentSpec, ReportSpec, RunSpec, flatten, load_run_spec, to_toml
from prsa_cli.tracking import runs as tags
from prsa_cli.tracking.logger import HEARTBEAT_TAG, RunLogger
from prsa_cli.tracking.provenance import git_state, hostname, package_versions, process_start_ticks
from prsa_cli.tracking.store import Store, local_dir, store_lock

if TYPE_CHECKING:
    from mlflow.entities import Run
    from rich.console import Console

    from prsa_cli.agents.trainer import EpisodeStats, Trainer


Outcome = Literal["FINISHED", "KILLED", "FAILED", "skipped"]
"""How a training run ended: MLflow's terminal statuses, or skipped (already trained)."""


@dataclass
class RunResult:
    """What happened to one (configuration, seed)."""

    run_id: str
    configuration: str
    seed: int
    status: Outcome
    steps: int
    last_sr: float | None = None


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
    h = run_spec.config_hash
    found = store.client.search_runs(
        [exp_id],
        filter_string=f"tags.`{tags.RUN_TYPE}` = 'config' and tags.`{tags.CONFIG_HASH}` = '{h}'",
        max_results=1,
    )
    if found:
        return str(found[0].info.run_id)
    run = store.client.create_run(
        exp_id,
        run_name=config.name,
        tags={
            tags.RUN_TYPE: "config",
            tags.EXPERIMENT: spec.tracking_name,
            tags.CONFIGURATION: config.name,
            tags.CONFIG_HASH: h,
            tags.ALGORITHM: config.algorithm.kind,
            tags.LABEL: config.display,
            tags.CONFIG_INDEX: str(spec.position(config.name)),
            tags.REPORT: spec.report.model_dump_json(),
            "mlflow.note.content": spec.description,
        },
    )
    _log_params(store, run.info.run_id, {"configuration": config.model_dump(mode="json")})
    store.client.set_terminated(run.info.run_id, "FINISHED")
    return str(run.info.run_id)


def _log_params(store: Store, run_id: str, doc: Mapping[str, Any]) -> None:
    from mlflow.entities import Param

    flat = flatten(dict(doc))
    params = [Param(k[:250], v[:6000]) for k, v in flat.items()]
    for start in range(0, len(params), 100):  # MLflow's limit per batch
        store.client.log_batch(run_id, params=params[start : start + 100])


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
        done = None if force else tags.complete_training_run(store, plan.experiment_id, run_spec.spec_hash)
        if done is not None:
            if console is not None:
                console.print(
                    f"{run_spec.configuration.display} seed {run_spec.seed}: already trained as run "
                    f"{done.info.run_id} (same spec hash); skipped. Use --force to train again.",
                    highlight=False,
                )
            results.append(RunResult(done.info.run_id, name, run_spec.seed, "skipped", _step_of(done)))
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
        if result.status == "KILLED":
            break
    return results


def _step_of(run: Run) -> int:
    value = run.data.tags.get(tags.STEP, "0")
    return int(value) if value.isdigit() else 0


def create_train_run(
    store: Store, run_spec: RunSpec, *, parent_id: str, report: ReportSpec, config_index: int
) -> str:
    """Create the child run of one seed and log everything known before training starts."""
    from mlflow.entities import RunTag

    config = run_spec.configuration
    experiment = store.ensure_experiment(run_spec.experiment)
    commit, dirty = git_state()
    versions = package_versions()
    evaluation_only = config.evaluation_only
    run_tags = {
        tags.RUN_TYPE: "train",
        tags.PARENT: parent_id,
        tags.EXPERIMENT: run_spec.experiment,
        tags.CONFIGURATION: config.name,
        tags.SEED: str(run_spec.seed),
        tags.SPEC_HASH: run_spec.spec_hash,
        tags.CONFIG_HASH: run_spec.config_hash,
        tags.ALGORITHM: config.algorithm.kind,
        tags.MODE: "evaluation-only" if evaluation_only else "reused" if config.policy_from else "trained",
        tags.LABEL: config.display,
        tags.CONFIG_INDEX: str(config_index),
        tags.REPORT: report.model_dump_json(),
        tags.EVAL_ENVS: json.dumps([s.label for s in config.evaluation.envs]),
        tags.GIT_COMMIT: commit,
        tags.GIT_DIRTY: str(dirty).lower(),
        tags.THREADS: str(getattr(config.algorithm, "threads", 1)),
        tags.VERSIONS: json.dumps(versions, sort_keys=True),
        tags.RUN_NAME: f"{config.name}-s{run_spec.seed}",
        tags.STEP: "0",
        "mlflow.source.git.commit": commit,
    }
    if config.evaluation.variant:  # tables use only the evaluations deployed this way
        run_tags[tags.EVAL_VARIANT] = config.evaluation.variant
    run_tags.update(_process_tags())
    run = store.client.create_run(experiment, tags=run_tags)
    run_id = str(run.info.run_id)
    params: dict[str, Any] = {
        "spec_hash": run_spec.spec_hash,
        "seed": run_spec.seed,
        "threads": getattr(config.algorithm, "threads", 1),
        "git_commit": commit,
        "git_dirty": dirty,
        **{f"version.{k}": v for k, v in versions.items()},
        **run_spec.model_dump(mode="json"),
    }
    _log_params(store, run_id, params)
    with tempfile.TemporaryDirectory(prefix="prsa-spec-") as tmp:
        (Path(tmp) / "spec.toml").write_text(
            f"# resolved spec of run {run_id}\n# spec hash: {run_spec.spec_hash}\n" + to_toml(run_spec)
        )
        (Path(tmp) / "spec.json").write_text(run_spec.model_dump_json(indent=1))
        store.client.log_artifacts(run_id, tmp)
    store.client.log_batch(run_id, tags=[RunTag(HEARTBEAT_TAG, f"{time.time():.3f}")])
    return run_id


def _process_tags() -> dict[str, str]:
    pid = os.getpid()
    return {tags.HOST: hostname(), tags.PID: str(pid), tags.PID_START: process_start_ticks(pid) or ""}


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
    if config.policy_from is not None:
        source = policy_source(store, run_spec)  # before the run exists: a missing source creates nothing
        run_id = create_train_run(
            store, run_spec, parent_id=parent_id, report=report, config_index=config_index
        )
        return _reuse_policy(store, run_id, run_spec, source, console)
    run_id = create_train_run(store, run_spec, parent_id=parent_id, report=report, config_index=config_index)
    if config.evaluation_only:
        store.client.set_terminated(run_id, "FINISHED")
        tags.span_children(store, run_id)
        if console is not None:
            console.print(
                f"{config.display} seed {run_spec.seed}: evaluation-only run {run_id} recorded "
                f"({config.algorithm.kind} needs no training).",
                highlight=False,
            )
        return RunResult(run_id, config.name, run_spec.seed, "FINISHED", 0)
    return _train(store, run_id, run_spec, checkpoint=None, console=console)


# =========================================================================== reuse
def policy_source(store: Store, run_spec: RunSpec) -> Run:
    """The newest complete training run that ``policy_from`` names, at this seed, with the same
    training (its logged spec is compared, so a run trained with other settings never counts)."""
    config = run_spec.configuration
    assert config.policy_from is not None
    exp_name, config_name = config.policy_from.split("/")
    fix = (
        f"Fix: train it first (prsa train experiments.toml --exp {exp_name} --config {config_name} "
        f"--seed {run_spec.seed}, or prsa sweep experiments.toml --exp {exp_name}), or import its bundle."
    )
    exp = store.experiment(exp_name)
    candidates = (
        [] if exp is None else tags.training_runs_of(store, exp.experiment_id, config_name, run_spec.seed)
    )
    wanted = config.training_identity()
    for run in candidates:
        if not tags.is_complete(store, run):
            continue
        spec_path = store.fetch_artifact(run, "spec.json")
        if spec_path is None:
            continue
        theirs = load_run_spec(spec_path.read_text(encoding="utf-8"), f"run {run.info.run_id}: spec.json")
        if theirs.configuration.training_identity() == wanted:
            return run
    raise NotFoundError(
        f"{run_spec.experiment}/{config.name} seed {run_spec.seed} takes its policy from "
        f"{config.policy_from}, which has no finished run with the same training at that seed. {fix}"
    )


def _reuse_policy(
    store: Store, run_id: str, run_spec: RunSpec, source: Run, console: Console | None
) -> RunResult:
    """Fill run ``run_id`` with the policy files and training curves of ``source`` and finish it."""
    from mlflow.entities import Metric, RunTag

    src = source.info.run_id
    status = "FAILED"
    try:
        metrics = [
            Metric(key, m.value, m.timestamp, m.step)
            for key in source.data.metrics
            for m in store.client.get_metric_history(src, key)
        ]
        for start in range(0, len(metrics), 1000):  # MLflow's limit per batch
            store.client.log_batch(run_id, metrics=metrics[start : start + 1000])
        with tempfile.TemporaryDirectory(prefix="prsa-reuse-") as tmp:
            for name in store.list_artifacts(source, "model"):
                path = store.fetch_artifact(source, name, Path(tmp) / "download")
                if path is not None and path.is_file():
                    (Path(tmp) / "model").mkdir(exist_ok=True)
                    (Path(tmp) / "model" / Path(name).name).write_bytes(path.read_bytes())
            store.client.log_artifacts(run_id, str(Path(tmp) / "model"), "model")
        progress = tags.run_progress(source)
        copied = {
            tags.POLICY_FROM: src,
            tags.STEP: str(progress.step),
            **({tags.LAST_EVAL_SR: f"{progress.last_sr}"} if progress.last_sr is not None else {}),
        }
        store.client.log_batch(run_id, tags=[RunTag(k, v) for k, v in copied.items()])
        status = "FINISHED"
    finally:
        store.client.set_terminated(run_id, status)
        tags.span_children(store, run_id)
    if console is not None:
        console.print(
            f"{run_spec.configuration.display} seed {run_spec.seed}: run {run_id} takes the policy of "
            f"{run_spec.configuration.policy_from} run {src} (not trained again).",
            highlight=False,
        )
    return RunResult(
        run_id, run_spec.configuration.name, run_spec.seed, "FINISHED", progress.step, progress.last_sr
    )


# =========================================================================== resume
def resume_run(run_id: str, *, checkpoint: Path | None = None, console: Console | None = None) -> RunResult:
    """Continue a KILLED, FAILED or stale training run from its newest local checkpoint."""
    from prsa_cli.agents import checkpoint as ckpt

    store = Store.open(create=False)
    run = tags.get_run(store, run_id)
    rid = str(run.info.run_id)
    kind = run.data.tags.get(tags.RUN_TYPE)
    if kind != "train":
        raise InputError(
            f"run {rid} is not a training run (type {kind or 'unknown'}); only training runs resume."
        )
    status = tags.display_status(run)
    if status == "FINISHED":
        raise InputError(f"run {rid} has FINISHED; there is nothing to resume.")
    if status == "RUNNING":
        raise InputError(
            f"run {rid} is still RUNNING (its process {run.data.tags.get(tags.PID, '?')} on "
            f"{run.data.tags.get(tags.HOST, '?')} is alive). Fix: stop it first, or wait."
        )
    if run.data.tags.get(tags.MODE) == "evaluation-only":
        raise InputError(f"run {rid} is evaluation-only (a planner); there is nothing to resume.")
    if run.data.tags.get(tags.MODE) == "reused":
        raise InputError(
            f"run {rid} was not trained: it takes its policy from another run (policy_from). Fix: run "
            "prsa train again for its experiment; it makes a new run once the source run is trained."
        )
    spec_path = store.fetch_artifact(run, "spec.json")
    if spec_path is None:
        raise CheckpointError(f"run {rid} has no spec.json artifact; it cannot be resumed.")
    run_spec = load_run_spec(spec_path.read_text(encoding="utf-8"), f"run {rid}: spec.json")
    if run_spec.spec_hash != run.data.tags.get(tags.SPEC_HASH):
        raise CheckpointError(f"run {rid}: the logged spec.json does not match the run's spec hash tag.")
    folder = local_dir(rid) / "checkpoints"
    path = checkpoint or ckpt.latest_checkpoint(folder)
    if path is None:
        raise CheckpointError(
            f"run {rid} has no checkpoint in {folder}: it was stopped before its first checkpoint, or it "
            "trained on another machine (checkpoints with the replay buffer stay local). Fix: train it again."
        )
    if not Path(path).is_file():
        raise CheckpointError(f"checkpoint {path} does not exist.")
    ckpt.load_checkpoint(path, spec_hash=run_spec.spec_hash)  # refuse a bad file before touching the run
    from mlflow.entities import RunTag

    resumes = int(run.data.tags.get(tags.RESUMES, "0") or 0) + 1
    store.client.update_run(rid, status="RUNNING")
    store.client.log_batch(
        rid,
        tags=[
            RunTag(k, v)
            for k, v in {
                **_process_tags(),
                tags.RESUMES: str(resumes),
                HEARTBEAT_TAG: f"{time.time():.3f}",
            }.items()
        ],
    )
    return _train(store, rid, run_spec, checkpoint=Path(path), console=console)


# =========================================================================== the loop
class _Tracker:
    """Trainer callback: metrics to MLflow, periodic fixed-task evaluation, milestones, progress."""

    def __init__(
        self, store: Store, run_id: str, run_spec: RunSpec, logger: RunLogger, progress: _Progress
    ) -> None:
        self.store, self.run_id, self.spec, self.logger, self.progress = (
            store,
            run_id,
            run_spec,
            logger,
            progress,
        )
        config = run_spec.configuration
        self.training = config.training
        self.trainer: Trainer | None = None
        self.next_eval = 0
        self.next_milestone = 0
        self.last_eval_step = -1
        self.last_sr: float | None = None
        self._eval_envs: list[tuple[str, Any, list[Any]]] | None = None

    def attach(self, trainer: Trainer) -> None:
        self.trainer = trainer
        step = trainer.global_step
        every = self.training.eval_every
        self.next_eval = (step // every + 1) * every if every else math.inf  # type: ignore[assignment]
        later = [m for m in sorted(self.training.milestones) if m > step]
        self.next_milestone = later[0] if later else math.inf  # type: ignore[assignment]

    # ---- Trainer callback hooks
    def on_episode_end(self, episode: EpisodeStats) -> None:
        step = episode.global_step
        metrics = {
            "charts/episodic_return": episode.episode_return,
            "charts/episode_length": float(episode.length),
        }
        record = episode.info.get("episode_record")
        if record is not None:
            metrics["train/R_Ae"] = record.reward_mean
            metrics["train/total_risk"] = record.risk_total
            metrics["train/success"] = 1.0 if record.outcome == "success" else 0.0
            metrics["train/collision"] = 1.0 if record.outcome == "collision" else 0.0
        self.logger.log_metrics(metrics, step)
        self.logger.set_tags({tags.STEP: str(step)})
        self.progress.update(step)
        if step >= self.next_milestone:
            self.upload_model(f"model/step_{step:09d}.pt")
            later = [m for m in sorted(self.training.milestones) if m > step]
            self.next_milestone = later[0] if later else math.inf  # type: ignore[assignment]
        if step >= self.next_eval:
            self.evaluate(step)
            while self.next_eval <= step:
                self.next_eval += self.training.eval_every

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        out = dict(metrics)
        if "charts/SPS" in out:
            out["charts/steps_per_s"] = out["charts/SPS"]
            self.progress.sps = out["charts/SPS"]
        self.logger.log_metrics(out, global_step)
        self.progress.update(global_step)

    def before_checkpoint(self, global_step: int) -> None:
        # Without this, a SIGKILL after the checkpoint file lands but before the logger's next
        # 2 s batch loses the metrics of the steps just before it: the resume does not retrace them.
        self.logger.flush()

    def on_checkpoint(self, global_step: int, path: Path) -> None:
        self.logger.set_tags({tags.CHECKPOINT: str(path), tags.CHECKPOINT_STEP: str(global_step)})

    # ---- evaluation and models
    def evaluate(self, step: int) -> None:
        """The fixed tasks of every ``training.eval_envs`` scenario, deterministic policy."""
        from prsa_cli.agents.trainer import AgentPolicy

        assert self.trainer is not None
        config = self.spec.configuration
        if self._eval_envs is None:
            self._eval_envs = []
            for scenario in self.training.eval_envs:
                world = load_scenario_world(scenario)
                env = make_env(config, world, seed=0, scenario=scenario)
                tasks = fixed_tasks(world, self.training.eval_episodes, config.evaluation.task_seed)
                self._eval_envs.append((scenario.label, env, tasks))
        out: dict[str, float] = {}
        for label, env, tasks in self._eval_envs:
            policy = AgentPolicy(self.trainer.agent, env.action_space)
            episodes = run_tasks(env, policy, tasks, seed=0, trajectories=False)
            summary = summary_metrics([e.record for e in episodes])
            for key in ("SR", "CR", "LR", "MNR", "MNS", "R_Ae"):
                out[f"eval/{label}/{key}"] = summary[key]
        first = self._eval_envs[0][0]
        self.last_sr = out[f"eval/{first}/SR"]
        self.last_eval_step = step
        self.logger.log_metrics(out, step)
        self.logger.set_tags({tags.LAST_EVAL_SR: f"{self.last_sr:.4f}"})
        self.progress.last_sr = self.last_sr

    def upload_model(self, artifact: str) -> None:
        """The policy alone (no replay buffer) as an artifact; ``load_policy`` reads it."""
        from prsa_cli.agents import checkpoint as ckpt

        assert self.trainer is not None
        folder, name = artifact.rsplit("/", 1)
        with tempfile.TemporaryDirectory(prefix="prsa-model-") as tmp:
            path = ckpt.write_file(Path(tmp) / name, self.trainer.checkpoint_payload(resumable=False))
            self.store.client.log_artifact(self.run_id, str(path), folder)

    def close(self) -> None:
        for _, env, _ in self._eval_envs or []:
            env.close()


class _Progress:
    """Rich progress of one training run on a terminal (steps, steps/s, ETA, last SR); silent otherwise."""

    def __init__(self, console: Console | None, description: str, total: int, start: int) -> None:
        self.sps: float | None = None
        self.last_sr: float | None = None
        self._bar: Any = None
        self._task: Any = None
        if console is not None and console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("steps"),
                TextColumn("{task.fields[sps]}"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[sr]}"),
                console=console,
            )
            self._bar.start()
            self._task = self._bar.add_task(description, total=total, completed=start, sps="", sr="")
        elif console is not None:
            console.print(f"training {description}: {total:,} steps", highlight=False)

    def update(self, step: int) -> None:
        if self._bar is None:
            return
        sps = f"{self.sps:,.0f} steps/s" if self.sps else ""
        sr = f"last eval SR {self.last_sr * 100:.0f}%" if self.last_sr is not None else ""
        self._bar.update(self._task, completed=step, sps=sps, sr=sr)

    def stop(self) -> None:
        if self._bar is not None:
            self._bar.stop()


@contextlib.contextmanager
def _stop_on_signals(event: threading.Event) -> Iterator[list[int]]:
    """SIGINT/SIGTERM set ``event`` (the trainer checkpoints and returns) instead of killing the process."""
    received: list[int] = []

    def handler(signum: int, _frame: object) -> None:
        received.append(signum)
        event.set()

    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield received
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _train(
    store: Store, run_id: str, run_spec: RunSpec, *, checkpoint: Path | None, console: Console | None
) -> RunResult:
    from prsa_cli.agents.trainer import Trainer

    config = run_spec.configuration
    training = config.training
    logger = RunLogger(store.client, run_id)
    stop = threading.Event()
    status: Outcome = "FAILED"
    steps = 0
    tracker: _Tracker | None = None
    progress: _Progress | None = None
    try:
        with _stop_on_signals(stop) as received:
            world = _training_world(config)
            env = make_env(config, world, seed=run_spec.seed)
            progress = _Progress(console, f"{config.display} s{run_spec.seed}", training.total_steps, 0)
            tracker = _Tracker(store, run_id, run_spec, logger, progress)
            trainer = Trainer(
                env,
                config.algorithm,  # type: ignore[arg-type]
                seed=run_spec.seed,
                total_steps=training.total_steps,
                checkpoint_dir=local_dir(run_id) / "checkpoints",
                checkpoint_every=training.checkpoint_every,
                keep_last_k=training.keep_checkpoints,
                callbacks=[tracker],  # type: ignore[list-item]
                spec_hash=run_spec.spec_hash,
                stop_event=stop,
            )
            if checkpoint is not None:
                trainer.load_checkpoint(checkpoint)
            tracker.attach(trainer)
            progress.update(trainer.global_step)
            result = trainer.run()
            steps = result.global_step
            progress.update(steps)
            if result.status == "interrupted":
                status = "KILLED"
                logger.set_tags(
                    {tags.STOPPED_BY: ",".join(signal.Signals(s).name for s in received) or "stop"}
                )
            else:
                if tracker.last_eval_step != steps and training.eval_every:
                    tracker.evaluate(steps)  # the curve ends at the final policy
                tracker.upload_model(MODEL_ARTIFACT)
                status = "FINISHED"
    except PrsaError as exc:
        logger.set_tags({tags.ERROR: exc.message[:5000]})
        raise
    finally:
        if progress is not None:
            progress.stop()
        if tracker is not None:
            tracker.close()
        logger.set_tags({tags.STEP: str(steps)} if steps else {})
        errors = logger.close()
        store.client.set_terminated(run_id, status)
        tags.span_children(store, run_id)
        if errors and console is not None:
            console.print(f"warning: {len(errors)} metric batch(es) could not be written: {errors[0]}")
    if console is not None:
        console.print(
            f"{config.display} seed {run_spec.seed}: run {run_id} {status} at step {steps:,}", highlight=False
        )
    return RunResult(run_id, config.name, run_spec.seed, status, steps, tracker.last_sr if tracker else None)


def _training_world(config: Any) -> Any:
    from prsa_cli.simulator.catalog import load_world

    return load_world(config.env.world.ref)
