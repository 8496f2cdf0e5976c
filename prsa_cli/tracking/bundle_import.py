"""``prsa import``: the runs of one or more bundles, written into the current store whole or not at all.

Every bundle is checked completely first (:func:`check_bundle`: the zip, every member,
every field, every tensor and packed file decoded), then written; if a write fails, the
store is put back as it was (:class:`~.bundle_undo.Undo`), so a refused or failed import
never leaves a run, an experiment or a file behind.

MLflow gives every created run a new id, so each imported run records the id it had
where it was first trained (``prsa.bundle.origin_run``), and the links between runs
(parent, evaluated run) are rewritten to the new ids. A run whose origin is already in
the store -- imported before, or the original itself -- is not imported again, and a
configuration run joins an existing one with the same configuration hash, so importing
twice creates no duplicates.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from prsa_cli.errors import InputError, PrsaError
from prsa_cli.tracking import runs as run_queries
from prsa_cli.tracking import tags as t
from prsa_cli.tracking.bundle_format import (
    TENSOR_SUFFIX,
    Bundle,
    BundleRun,
    read_tensor_file,
    run_member,
    unpack_trajectories,
)
from prsa_cli.tracking.bundle_read import read_bundle
from prsa_cli.tracking.bundle_undo import Undo
from prsa_cli.tracking.filters import tag_equals
from prsa_cli.tracking.store import Store, TrackingError, local_dir
from prsa_cli.tracking.tags import RunType
from prsa_cli.tracking.writes import METRICS_PER_BATCH, PARAMS_PER_BATCH


@dataclass
class ImportReport:
    bundle: Path
    imported: dict[str, int] = field(default_factory=dict)  # run type -> runs created
    already_there: int = 0
    id_map: dict[str, str] = field(default_factory=dict)  # bundle run id -> run id in this store


def import_bundles(paths: Sequence[Path]) -> list[ImportReport]:
    """Import every bundle of ``paths`` into the current store: all are checked whole before
    the first write, and the writes of all of them land together or not at all."""
    with tempfile.TemporaryDirectory(prefix="prsa-import-") as tmp:
        bundles = [check_bundle(p, Path(tmp) / str(i)) for i, p in enumerate(paths)]
        store = Store.open(create=True)
        with Undo(store) as undo:
            reports: list[ImportReport] = []
            experiments: dict[str, str] = {}
            try:
                for bundle in bundles:
                    reports.append(ImportReport(bundle.path))
                    _import_one(store, bundle, undo, reports[-1], experiments)
            except BaseException as exc:
                how = undo.rollback()
                if not isinstance(exc, Exception):  # Ctrl-C: taken back, and stopped as asked
                    raise
                raise _write_failed(exc, store, reports[-1].bundle, how) from None
            return reports


def check_bundle(path: Path, into: Path) -> Bundle:
    """Read ``path`` (:func:`~.bundle_read.read_bundle`) and decode every tensor and packed
    trajectories member, so that a bad one refuses the bundle before any write."""
    bundle = read_bundle(path, into)
    for run in bundle.runs.values():
        for member in _tensor_members(run):
            read_tensor_file(bundle.member(member), f"{bundle.path}: {member}")
        for rel in run.packed_artifacts:
            member = run_member(run.run_id, "packed", rel + TENSOR_SUFFIX)
            unpack_trajectories(bundle.member(member).read_bytes(), f"{bundle.path}: {member}")
    return bundle


def _tensor_members(run: BundleRun) -> list[str]:
    return [run_member(run.run_id, "tensors", a + TENSOR_SUFFIX) for a in run.tensor_artifacts] + [
        run_member(run.run_id, "local", c + TENSOR_SUFFIX) for c in run.local_checkpoints
    ]


def _write_failed(exc: Exception, store: Store, bundle: Path, how: str) -> PrsaError:
    """The error of a write that failed after every check passed: the store's side, not the bundle's."""
    if isinstance(exc, PrsaError):
        return type(exc)(f"{exc.message.rstrip('.')} (importing {bundle}: {how}).")
    from mlflow.exceptions import MlflowException

    text = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
    if isinstance(exc, MlflowException) and exc.error_code == "INVALID_PARAMETER_VALUE":
        return InputError(
            f"bundle {bundle}: the tracking store {store.uri} refused a run ({text}); nothing was "
            f"imported: {how}. Fix: this MLflow has a rule prsa does not check; import into a store "
            "of the MLflow version in prsa's requirements."
        )
    return TrackingError(
        f"bundle {bundle}: writing to the tracking store {store.uri} failed ({text}); nothing was "
        f"imported: {how}. Fix: check the store (disk space, MLFLOW_TRACKING_URI, the server), "
        "then import again."
    )


def _import_one(
    store: Store, bundle: Bundle, undo: Undo, report: ImportReport, experiments: dict[str, str]
) -> None:
    for run in bundle.runs.values():  # parents and evaluated runs first
        if run.experiment not in experiments:
            created = store.experiment(run.experiment) is None  # absent, or deleted (then restored)
            experiments[run.experiment] = store.ensure_experiment(run.experiment)
            undo.experiment(experiments[run.experiment], created)
        exp_id = experiments[run.experiment]
        existing = _already_there(store, exp_id, run)
        if existing is not None:
            report.id_map[run.run_id] = existing
            report.already_there += 1
            continue
        report.id_map[run.run_id] = _create_run(store, exp_id, bundle, run, report.id_map, undo)
        kind = run.tags.get(t.RUN_TYPE, "other")
        report.imported[kind] = report.imported.get(kind, 0) + 1


def origin_of(run: BundleRun) -> str:
    return run.tags.get(t.BUNDLE_ORIGIN, run.run_id)


def _already_there(store: Store, exp_id: str, run: BundleRun) -> str | None:
    origin = origin_of(run)  # a run id (checked): safe to look up and to quote
    try:
        same = store.client.get_run(origin)
        if same.info.lifecycle_stage == "active" and same.info.experiment_id == exp_id:
            return origin  # exported from this very store
    except Exception:  # MlflowException(RESOURCE_DOES_NOT_EXIST): not this store's run
        pass
    if run.tags.get(t.RUN_TYPE) == RunType.CONFIG and run.tags.get(t.CONFIG_HASH):
        return run_queries.config_run(store, exp_id, run.tags[t.CONFIG_HASH])
    found = store.client.search_runs(
        [exp_id], filter_string=tag_equals(t.BUNDLE_ORIGIN, origin), max_results=1
    )
    return str(found[0].info.run_id) if found else None


def _create_run(
    store: Store, exp_id: str, bundle: Bundle, run: BundleRun, id_map: dict[str, str], undo: Undo
) -> str:
    from mlflow.entities import RunTag

    run_tags = {k: v for k, v in run.tags.items() if k != t.BUNDLE_ORIGIN}
    for key in (t.PARENT, t.SOURCE_RUN):
        if key in run_tags:
            run_tags[key] = id_map[run_tags[key]]  # written before this run (write order)
    new = store.client.create_run(exp_id, start_time=run.start_time, tags=run_tags)
    new_id = str(new.info.run_id)
    undo.run(new_id, str(new.info.artifact_uri or ""))
    _log_data(store, new_id, bundle, run)
    _log_files(store, new_id, bundle, run, undo)
    store.client.set_terminated(new_id, run.status, end_time=run.end_time)
    provenance = {
        t.BUNDLE_ORIGIN: origin_of(run),
        t.BUNDLE_SOURCE: f"{bundle.path.name} sha256:{bundle.sha256[:16]}",
    }
    store.client.log_batch(new_id, tags=[RunTag(k, v) for k, v in provenance.items()])  # last: marks it whole
    return new_id


def _log_data(store: Store, new_id: str, bundle: Bundle, run: BundleRun) -> None:
    from mlflow.entities import Metric, Param

    params = [Param(k, v) for k, v in sorted(run.params.items())]
    for start in range(0, len(params), PARAMS_PER_BATCH):
        store.client.log_batch(new_id, params=params[start : start + PARAMS_PER_BATCH])
    metrics = [
        Metric(key, value, timestamp, step)
        for key, points in bundle.metrics[run.run_id].items()
        for step, timestamp, value in points
    ]
    for start in range(0, len(metrics), METRICS_PER_BATCH):
        store.client.log_batch(new_id, metrics=metrics[start : start + METRICS_PER_BATCH])


def _log_files(store: Store, new_id: str, bundle: Bundle, run: BundleRun, undo: Undo) -> None:
    """The run's artifacts (unpacked, checkpoints written as .pt again) and local checkpoints."""
    from prsa_cli.agents import checkpoint as ckpt

    with tempfile.TemporaryDirectory(prefix="prsa-import-run-") as tmp:
        staged = Path(tmp)
        for rel in run.artifacts:
            target = staged / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(bundle.member(run_member(run.run_id, "artifacts", rel)), target)
        for rel in run.packed_artifacts:
            member = run_member(run.run_id, "packed", rel + TENSOR_SUFFIX)
            target = staged / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(unpack_trajectories(bundle.member(member).read_bytes(), member))
        for rel in run.tensor_artifacts:
            member = run_member(run.run_id, "tensors", rel + TENSOR_SUFFIX)
            ckpt.write_file(staged / rel, read_tensor_file(bundle.member(member), member))
        if any(staged.iterdir()):
            store.client.log_artifacts(new_id, str(staged))
    if run.local_checkpoints:
        undo.folder(local_dir(new_id))
    for name in run.local_checkpoints:
        member = run_member(run.run_id, "local", name + TENSOR_SUFFIX)
        ckpt.write_file(
            local_dir(new_id) / "checkpoints" / name, read_tensor_file(bundle.member(member), member)
        )


def describe(report: ImportReport) -> dict[str, Any]:
    return {
        "bundle": str(report.bundle),
        "imported": report.imported,
        "already_there": report.already_there,
        "id_map": report.id_map,
    }
