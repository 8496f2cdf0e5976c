"""``policy_from`` configurations: a seed's run that takes another run's policy instead of training.

The paper evaluates one trained IRSAC+PRSA+R1 policy in several tables; a configuration
with ``policy_from = "EXPERIMENT/CONFIGURATION"`` records a run per seed that carries the
source run's policy files and training curves, so each table reads its own experiment.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.errors import NotFoundError
from prsa_cli.experiments.run_result import RunResult
from prsa_cli.experiments.spec import RunSpec, load_run_spec
from prsa_cli.tracking import runs, tags, writes
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.tags import RunStatus

if TYPE_CHECKING:
    from rich.console import Console

    from prsa_cli.tracking.store import Store


def policy_source(store: Store, run_spec: RunSpec) -> TrainRun:
    """The newest complete training run that ``policy_from`` names, at this seed, with the same
    training (its logged spec is compared, so a run trained with other settings never counts)."""
    config = run_spec.configuration
    assert config.policy_from is not None, "only a policy_from configuration has a source"
    exp_name, config_name = config.policy_from.split("/")
    fix = (
        f"Fix: train it first (prsa train experiments.toml --exp {exp_name} --config {config_name} "
        f"--seed {run_spec.seed}, or prsa sweep experiments.toml --exp {exp_name}), or import its bundle."
    )
    exp = store.experiment(exp_name)
    candidates = (
        [] if exp is None else runs.training_runs_of(store, exp.experiment_id, config_name, run_spec.seed)
    )
    wanted = config.training_identity()
    for run in candidates:
        if not run.complete:
            continue
        spec_path = store.fetch_artifact(run, "spec.json")
        if spec_path is None:
            continue
        theirs = load_run_spec(spec_path.read_text(encoding="utf-8"), f"run {run.run_id}: spec.json")
        if theirs.configuration.training_identity() == wanted:
            return run
    raise NotFoundError(
        f"{run_spec.experiment}/{config.name} seed {run_spec.seed} takes its policy from "
        f"{config.policy_from}, which has no finished run with the same training at that seed. {fix}"
    )


def _copy_models(store: Store, source: TrainRun, run_id: str) -> None:
    with tempfile.TemporaryDirectory(prefix="prsa-reuse-") as tmp:
        for name in store.list_artifacts(source, "model"):
            path = store.fetch_artifact(source, name, Path(tmp) / "download")
            if path is not None and path.is_file():
                (Path(tmp) / "model").mkdir(exist_ok=True)
                (Path(tmp) / "model" / Path(name).name).write_bytes(path.read_bytes())
        writes.log_artifacts(store, run_id, Path(tmp) / "model", "model")


def reuse_policy(
    store: Store, run_id: str, run_spec: RunSpec, source: TrainRun, console: Console | None
) -> RunResult:
    """Fill run ``run_id`` with the policy files and training curves of ``source`` and finish it."""
    status = RunStatus.FAILED
    try:
        writes.copy_metrics(store, source, run_id)
        _copy_models(store, source, run_id)
        copied = {
            tags.POLICY_FROM: source.origin,  # its original id: an imported copy is found by it anywhere
            tags.STEP: str(source.step),
            **({tags.LAST_EVAL_SR: f"{source.last_sr}"} if source.last_sr is not None else {}),
        }
        writes.set_tags(store, run_id, copied)
        status = RunStatus.FINISHED
    finally:
        writes.finish(store, run_id, status)
    if console is not None:
        console.print(
            f"{run_spec.configuration.display} seed {run_spec.seed}: run {run_id} takes the policy of "
            f"{run_spec.configuration.policy_from} run {source.run_id} (not trained again).",
            highlight=False,
        )
    config = run_spec.configuration
    return RunResult(run_id, config.name, run_spec.seed, RunStatus.FINISHED, source.step, source.last_sr)
