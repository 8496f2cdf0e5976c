"""Creating and finishing prsa's runs: every write to the MLflow store outside the bundles.

The callers (training, evaluation, sweeps) describe a run with plain values
(:class:`NewTrainRun`, :class:`NewEvalRun`, :class:`NewConfigRun`); the tags, the run
name, the provenance (git commit and dirty flag, package versions, host, pid) and
MLflow's batch limits are handled here.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from prsa_cli.tracking import tags as t
from prsa_cli.tracking.logger import HEARTBEAT_TAG, RunLogger
from prsa_cli.tracking.params import flatten
from prsa_cli.tracking.provenance import git_state, hostname, package_versions, process_start_ticks
from prsa_cli.tracking.tags import Mode, RunStatus, RunType

if TYPE_CHECKING:
    from prsa_cli.tracking.records import RunRecord
    from prsa_cli.tracking.store import Store

PARAMS_PER_BATCH = 100  # MLflow's limit per log_batch call
METRICS_PER_BATCH = 1000  # MLflow's limit per log_batch call
PARAM_KEY_LIMIT = 250  # [characters] MLflow's param key limit
PARAM_VALUE_LIMIT = 6000  # [characters] MLflow's param value limit
TAG_VALUE_LIMIT = 5000  # [characters] kept well inside MLflow's tag value limit


@dataclass(frozen=True)
class NewConfigRun:
    """A configuration's parent run."""

    experiment: str
    configuration: str
    config_hash: str
    algorithm: str
    label: str
    config_index: int
    report_json: str
    description: str
    configuration_doc: Mapping[str, Any]  # logged as flattened params


@dataclass(frozen=True)
class NewTrainRun:
    """A seed's training run, as the spec describes it."""

    parent: str
    experiment: str
    configuration: str
    seed: int
    spec_hash: str
    config_hash: str
    algorithm: str
    mode: Mode
    label: str
    config_index: int
    report_json: str
    eval_envs: Sequence[str]
    threads: int
    variant: str  # the deployment its evaluations use ('' for plain)
    spec_doc: Mapping[str, Any]  # the resolved run spec, logged as flattened params
    spec_toml: str
    spec_json: str


@dataclass(frozen=True)
class NewEvalRun:
    """An evaluation of one training run: a child of it."""

    source: RunRecord
    configuration: str
    label: str
    seed: int
    spec_hash: str
    envs: Sequence[str]
    variant: str
    params: Mapping[str, str]


def process_tags() -> dict[str, str]:
    """The tags that let ``display_status`` tell a live run from a stale one."""
    pid = os.getpid()
    return {t.HOST: hostname(), t.PID: str(pid), t.PID_START: process_start_ticks(pid) or ""}


def log_params(store: Store, run_id: str, doc: Mapping[str, Any]) -> None:
    """``doc`` flattened to dotted keys, truncated to MLflow's limits, in batches."""
    from mlflow.entities import Param

    flat = flatten(dict(doc))
    params = [Param(k[:PARAM_KEY_LIMIT], v[:PARAM_VALUE_LIMIT]) for k, v in flat.items()]
    for start in range(0, len(params), PARAMS_PER_BATCH):
        store.client.log_batch(run_id, params=params[start : start + PARAMS_PER_BATCH])


def set_tags(store: Store, run_id: str, values: Mapping[str, str]) -> None:
    from mlflow.entities import RunTag

    if values:
        store.client.log_batch(run_id, tags=[RunTag(k, v) for k, v in values.items()])


def finish(store: Store, run_id: str, status: RunStatus, *, span: bool = True) -> None:
    """Mark a run terminated with ``status``; with ``span``, stretch its configuration run's end."""
    from prsa_cli.tracking.runs import span_children

    store.client.set_terminated(run_id, str(status))
    if span:
        span_children(store, run_id)


def mark_running(store: Store, run_id: str, resumes: int) -> None:
    """A resumed run: RUNNING again, owned by this process, with the commit it resumes at
    appended to ``prsa.resume_commits`` (a run may end up trained by more than one commit)."""
    store.client.update_run(run_id, status=str(RunStatus.RUNNING))
    earlier = json.loads(store.client.get_run(run_id).data.tags.get(t.RESUME_COMMITS, "[]"))
    commit, dirty = git_state()
    set_tags(
        store,
        run_id,
        {
            **process_tags(),
            t.RESUMES: str(resumes),
            t.RESUME_COMMITS: json.dumps([*earlier, [commit, dirty]]),
            HEARTBEAT_TAG: f"{time.time():.3f}",
        },
    )


def log_artifacts(store: Store, run_id: str, folder: Path, artifact_path: str | None = None) -> None:
    store.client.log_artifacts(run_id, str(folder), artifact_path)


def log_artifact(store: Store, run_id: str, path: Path, artifact_path: str | None = None) -> None:
    store.client.log_artifact(run_id, str(path), artifact_path)


def run_logger(store: Store, run_id: str) -> RunLogger:
    """The batched, asynchronous metric logger of one run."""
    return RunLogger(store.client, run_id)


def copy_metrics(store: Store, source: RunRecord, run_id: str) -> None:
    """Every point of every metric of ``source``, logged again on ``run_id``."""
    from mlflow.entities import Metric

    metrics = [
        Metric(key, m.value, m.timestamp, m.step)
        for key in source.metrics
        for m in store.client.get_metric_history(source.run_id, key)
    ]
    for start in range(0, len(metrics), METRICS_PER_BATCH):
        store.client.log_batch(run_id, metrics=metrics[start : start + METRICS_PER_BATCH])


def create_config_run(store: Store, experiment_id: str, new: NewConfigRun) -> str:
    """The parent run of one configuration, FINISHED at once (its seeds stretch its end)."""
    run = store.client.create_run(
        experiment_id,
        run_name=new.configuration,
        tags={
            t.RUN_TYPE: RunType.CONFIG,
            t.EXPERIMENT: new.experiment,
            t.CONFIGURATION: new.configuration,
            t.CONFIG_HASH: new.config_hash,
            t.ALGORITHM: new.algorithm,
            t.LABEL: new.label,
            t.CONFIG_INDEX: str(new.config_index),
            t.REPORT: new.report_json,
            "mlflow.note.content": new.description,
        },
    )
    run_id = str(run.info.run_id)
    log_params(store, run_id, {"configuration": dict(new.configuration_doc)})
    finish(store, run_id, RunStatus.FINISHED, span=False)
    return run_id


def _train_tags(
    new: NewTrainRun, commit: str, dirty: bool | None, versions: Mapping[str, str]
) -> dict[str, str]:
    out = {
        t.RUN_TYPE: str(RunType.TRAIN),
        t.PARENT: new.parent,
        t.EXPERIMENT: new.experiment,
        t.CONFIGURATION: new.configuration,
        t.SEED: str(new.seed),
        t.SPEC_HASH: new.spec_hash,
        t.CONFIG_HASH: new.config_hash,
        t.ALGORITHM: new.algorithm,
        t.MODE: str(new.mode),
        t.LABEL: new.label,
        t.CONFIG_INDEX: str(new.config_index),
        t.REPORT: new.report_json,
        t.EVAL_ENVS: json.dumps(list(new.eval_envs)),
        t.GIT_COMMIT: commit,
        t.GIT_DIRTY: str(dirty).lower(),
        t.THREADS: str(new.threads),
        t.VERSIONS: json.dumps(dict(versions), sort_keys=True),
        t.RUN_NAME: f"{new.configuration}-s{new.seed}",
        t.STEP: "0",
        "mlflow.source.git.commit": commit,
    }
    if new.variant:  # tables use only the evaluations deployed this way
        out[t.EVAL_VARIANT] = new.variant
    return out


def create_train_run(store: Store, new: NewTrainRun) -> str:
    """The child run of one seed, with everything known before training starts: its spec
    (flattened params, ``spec.toml``, ``spec.json``), seed, threads, commit and versions."""
    experiment_id = store.ensure_experiment(new.experiment)
    commit, dirty = git_state()
    versions = package_versions()
    run_tags = {**_train_tags(new, commit, dirty, versions), **process_tags()}
    run_id = str(store.client.create_run(experiment_id, tags=run_tags).info.run_id)
    params: dict[str, Any] = {
        "spec_hash": new.spec_hash,
        "seed": new.seed,
        "threads": new.threads,
        "git_commit": commit,
        "git_dirty": dirty,
        **{f"version.{k}": v for k, v in versions.items()},
        **new.spec_doc,
    }
    log_params(store, run_id, params)
    with tempfile.TemporaryDirectory(prefix="prsa-spec-") as tmp:
        header = f"# resolved spec of run {run_id}\n# spec hash: {new.spec_hash}\n"
        (Path(tmp) / "spec.toml").write_text(header + new.spec_toml)
        (Path(tmp) / "spec.json").write_text(new.spec_json)
        log_artifacts(store, run_id, Path(tmp))
    set_tags(store, run_id, {HEARTBEAT_TAG: f"{time.time():.3f}"})
    return run_id


def create_eval_run(store: Store, new: NewEvalRun) -> str:
    """The evaluation run, a child of the training run it evaluates, with its tags and params."""
    from mlflow.entities import Param

    source = new.source
    commit, dirty = git_state()
    eval_tags = {
        t.RUN_TYPE: str(RunType.EVAL),
        t.SOURCE_RUN: source.run_id,
        t.PARENT: source.run_id,
        t.EXPERIMENT: source.experiment,
        t.CONFIGURATION: new.configuration,
        t.SEED: str(new.seed),
        t.SPEC_HASH: new.spec_hash,
        t.ENVS: json.dumps(list(new.envs)),
        t.HOST: hostname(),
        t.LABEL: new.label,
        t.CONFIG_INDEX: source.tags.get(t.CONFIG_INDEX, "0"),
        t.RUN_NAME: f"eval-{new.configuration}-s{new.seed}",
        t.GIT_COMMIT: commit,
        t.GIT_DIRTY: str(dirty).lower(),
    }
    if new.variant:
        eval_tags[t.EVAL_VARIANT] = new.variant
        eval_tags[t.RUN_NAME] += f"-{new.variant}"
    eval_id = str(store.client.create_run(source.experiment_id, tags=eval_tags).info.run_id)
    store.client.log_batch(eval_id, params=[Param(k, v) for k, v in new.params.items()])
    return eval_id


def record_shipped_policy(
    store: Store, run_id: str, model_dir: Path, *, policy_sha: str, source_run: str
) -> None:
    """Fill the run of a shipped policy file: its model artifact and where it came from."""
    log_artifacts(store, run_id, model_dir, "model")
    set_tags(store, run_id, {t.MODE: str(Mode.SHIPPED), t.POLICY_SHA: policy_sha, t.POLICY_FROM: source_run})
    finish(store, run_id, RunStatus.FINISHED, span=False)


def mark_worker_died(store: Store, run_id: str, reason: str) -> None:
    """A sweep's run whose worker process died: FAILED, with the reason."""
    store.client.set_terminated(run_id, str(RunStatus.FAILED))
    set_tags(store, run_id, {t.SWEEP_WORKER_DIED: reason[:TAG_VALUE_LIMIT]})


def mark_superseded(store: Store, run_id: str, reason: str) -> None:
    """A run that could not resume here and is trained again in a new run: FAILED, and why."""
    if store.client.get_run(run_id).info.status != RunStatus.FINISHED:
        store.client.set_terminated(run_id, str(RunStatus.FAILED))
    set_tags(store, run_id, {t.SWEEP_SUPERSEDED: f"trained again in a new run: {reason}"[:TAG_VALUE_LIMIT]})
