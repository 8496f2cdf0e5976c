"""``prsa resume``: continue a KILLED, FAILED or stale training run from its newest local checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.errors import CheckpointError, InputError
from prsa_cli.experiments.run_result import RunResult
from prsa_cli.experiments.spec import RunSpec, load_run_spec
from prsa_cli.experiments.training import train_loop
from prsa_cli.tracking import runs, writes
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.store import Store, local_dir
from prsa_cli.tracking.tags import RunStatus

if TYPE_CHECKING:
    from rich.console import Console


def _resumable(store: Store, run_id: str) -> TrainRun:
    """The training run ``run_id``, if it can resume (InputError saying why not, otherwise)."""
    run = runs.get_run(store, run_id)
    rid = run.run_id
    if not isinstance(run, TrainRun):
        kind = run.run_type or "unknown"
        raise InputError(f"run {rid} is not a training run (type {kind}); only training runs resume.")
    status = runs.display_status(run)
    if status == RunStatus.FINISHED:
        raise InputError(f"run {rid} has FINISHED; there is nothing to resume.")
    if status == RunStatus.RUNNING:
        raise InputError(
            f"run {rid} is still RUNNING (its process {run.pid or '?'} on {run.host or '?'} is alive). "
            "Fix: stop it first, or wait."
        )
    if run.evaluation_only:
        raise InputError(f"run {rid} is evaluation-only (a planner); there is nothing to resume.")
    if run.reused:
        raise InputError(
            f"run {rid} was not trained: it takes its policy from another run (policy_from). Fix: run "
            "prsa train again for its experiment; it makes a new run once the source run is trained."
        )
    return run


def _logged_spec(store: Store, run: TrainRun) -> RunSpec:
    spec_path = store.fetch_artifact(run, "spec.json")
    if spec_path is None:
        raise CheckpointError(f"run {run.run_id} has no spec.json artifact; it cannot be resumed.")
    run_spec = load_run_spec(spec_path.read_text(encoding="utf-8"), f"run {run.run_id}: spec.json")
    if run_spec.spec_hash != run.spec_hash:
        raise CheckpointError(
            f"run {run.run_id}: the logged spec.json does not match the run's spec hash tag."
        )
    return run_spec


def resume_run(run_id: str, *, checkpoint: Path | None = None, console: Console | None = None) -> RunResult:
    """Continue a KILLED, FAILED or stale training run from its newest local checkpoint."""
    from prsa_cli.agents import checkpoint as ckpt

    store = Store.open(create=False)
    run = _resumable(store, run_id)
    rid = run.run_id
    run_spec = _logged_spec(store, run)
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
    writes.mark_running(store, rid, run.resumes + 1)
    return train_loop(store, rid, run_spec, checkpoint=Path(path), console=console)
