"""``prsa export`` and ``prsa import``: tracked runs as a file that travels with the repository.

Export reads one MLflow experiment (or some of its configurations or runs) and writes
a bundle (:mod:`.bundle_format`): every selected run with its parents (configuration
runs) and its evaluation runs, their status, start and end times, tags, params,
metric histories and artifacts. The final policy ``model/final.pt`` travels as the
actor alone (what evaluation needs); ``--full`` keeps the whole agent (critics,
optimizers), the milestone policies, the newest local checkpoint with its replay
buffer (so an imported run can also be resumed) and the evaluation figures (PNG),
which are otherwise left out: ``prsa figure`` draws them again from the trajectories.

Import writes the runs of one or more bundles into the current store (the embedded
one or an ``mlflow server``). MLflow gives every created run a new id, so each
imported run records the id it had where it was first trained
(``prsa.bundle.origin_run``), and the links between runs (parent, evaluated run) are
rewritten to the new ids. A run whose origin is already in the store -- imported
before, or the original itself -- is not imported again, and a configuration run
joins an existing one with the same configuration hash, so importing twice creates
no duplicates. Every bundle is checked whole before the first write; if a write fails
half-way, the runs created so far are deleted again.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from prsa_cli.errors import InputError
from prsa_cli.tracking import runs as tags
from prsa_cli.tracking.bundle_format import (
    TENSOR_SUFFIX,
    Bundle,
    BundleRun,
    BundleWriter,
    metrics_doc,
    pack_trajectories,
    read_bundle,
    read_metrics,
    read_tensor_file,
    run_member,
    tensor_file_bytes,
    unpack_trajectories,
)
from prsa_cli.tracking.store import Store, local_dir

if TYPE_CHECKING:
    from mlflow.entities import Run

TERMINAL = ("FINISHED", "KILLED", "FAILED")
_METRIC_BATCH = 1000  # MLflow's limit of metrics per log_batch
_PARAM_BATCH = 100  # and of params
_TAG_BATCH = 100


@dataclass
class ExportReport:
    path: Path
    experiment: str
    runs: dict[str, int]  # run type -> count
    skipped_unfinished: list[str]
    bytes: int


@dataclass
class ImportReport:
    bundle: Path
    imported: dict[str, int] = field(default_factory=dict)  # run type -> runs created
    already_there: int = 0
    id_map: dict[str, str] = field(default_factory=dict)  # bundle run id -> run id in this store


# =========================================================================== export
def export_runs(
    experiment: str,
    out: Path,
    *,
    configurations: Sequence[str] = (),
    run_ids: Sequence[str] = (),
    full: bool = False,
    newest_evals: bool = False,
) -> ExportReport:
    """Write the selected runs of MLflow experiment ``experiment`` as a bundle at ``out``.

    ``newest_evals`` keeps only the evaluation runs the tables read (:func:`newest_evaluations`);
    the superseded ones stay behind."""
    store = Store.open(create=False)
    exp = store.experiment(experiment)
    if exp is None:
        names = ", ".join(sorted(e.name for e in store.prsa_experiments())) or "none"
        raise InputError(
            f"--exp {experiment}: the tracking store {store.uri} has no such experiment (it has: {names}). "
            "Fix: name an experiment that has runs (see prsa runs)."
        )
    everything = _experiment_runs(store, exp.experiment_id)
    chosen = _select(store, everything, experiment, configurations, run_ids)
    unfinished = [r for r in chosen.values() if r.info.status not in TERMINAL]
    for run in unfinished:  # an unfinished run and what hangs below it stay behind
        chosen.pop(run.info.run_id, None)
    chosen = {k: r for k, r in chosen.items() if _ancestors_present(r, chosen)}
    if newest_evals:
        keep = newest_evaluations(chosen.values())
        chosen = {k: r for k, r in chosen.items() if r.data.tags.get(tags.RUN_TYPE) != "eval" or k in keep}
    if not chosen:
        raise InputError(
            f"--exp {experiment}: no finished run to export"
            + (f" ({len(unfinished)} still running or stale)" if unfinished else "")
            + ". Fix: wait for the runs to end, or check --config / --run (see prsa runs)."
        )
    if out.is_dir():
        suffix = "-" + "-".join(configurations) if configurations else ""
        out = out / f"{experiment}{suffix}.zip"
    elif out.suffix != ".zip":
        raise InputError(
            f"{out}: a bundle is written as a .zip file, or into an existing folder. "
            f"Fix: name it {out.with_suffix('.zip').name}, or create the folder first."
        )
    writer = BundleWriter()
    counts: dict[str, int] = {}
    # an imported run travels under its original id, so that exporting an imported bundle again
    # gives the same bytes (a fresh clone that re-exports changes nothing)
    origins = {rid: run.data.tags.get(tags.BUNDLE_ORIGIN, rid) for rid, run in chosen.items()}
    with tempfile.TemporaryDirectory(prefix="prsa-export-") as tmp:
        for run in chosen.values():
            _add_run(store, writer, run, full, Path(tmp) / run.info.run_id, origins)
            kind = run.data.tags.get(tags.RUN_TYPE, "other")
            counts[kind] = counts.get(kind, 0) + 1
    size = writer.write(out, experiments=[experiment], runs=[origins[rid] for rid in chosen], full=full)
    return ExportReport(out, experiment, counts, [r.info.run_id for r in unfinished], size)


def _experiment_runs(store: Store, experiment_id: str) -> dict[str, Run]:
    runs: dict[str, Run] = {}
    token: str | None = None
    while True:
        page = store.client.search_runs([experiment_id], max_results=1000, page_token=token)
        runs.update({r.info.run_id: r for r in page if tags.RUN_TYPE in r.data.tags})
        token = page.token
        if not token:
            return runs


def _select(
    store: Store,
    everything: dict[str, Run],
    experiment: str,
    configurations: Sequence[str],
    run_ids: Sequence[str],
) -> dict[str, Run]:
    """The runs asked for, their ancestors, and every run below them (evaluations)."""
    chosen: dict[str, Run] = {}
    if configurations:
        known = {r.data.tags.get(tags.CONFIGURATION) for r in everything.values()}
        for name in configurations:
            if name not in known:
                raise InputError(
                    f"--config {name}: experiment {experiment} has no runs of that configuration "
                    f"(it has: {', '.join(sorted(k for k in known if k))}). Fix: name one of those."
                )
        chosen = {
            k: r for k, r in everything.items() if r.data.tags.get(tags.CONFIGURATION) in configurations
        }
    for raw in run_ids:
        run = tags.get_run(store, raw)
        if run.info.run_id not in everything:
            raise InputError(
                f"--run {raw}: run {run.info.run_id} belongs to another experiment, not {experiment}. "
                "Fix: export it with that experiment's --exp."
            )
        chosen[run.info.run_id] = run
    if not configurations and not run_ids:
        chosen = dict(everything)
    for run in list(chosen.values()):  # ancestors
        parent = run.data.tags.get(tags.PARENT)
        while parent and parent in everything and parent not in chosen:
            chosen[parent] = everything[parent]
            parent = everything[parent].data.tags.get(tags.PARENT)
    grew = True
    while grew:  # descendants
        grew = False
        for key, run in everything.items():
            if key not in chosen and run.data.tags.get(tags.PARENT) in chosen:
                chosen[key] = run
                grew = True
    return chosen


def newest_evaluations(runs: Iterable[Run]) -> set[str]:
    """The ids of the evaluation runs among ``runs`` that some table reads.

    As :func:`prsa_cli.experiments.tables.collect_eval_sets` reads them: of each training run's
    :func:`~prsa_cli.tracking.runs.deployed_evaluations`, each one that is the newest to cover
    some env. Older evaluations of the same envs,
    killed ones and those of another deployment (``prsa eval --shield on`` of a plain
    configuration) are what a table never shows.
    """
    runs = list(runs)
    evals = [r for r in runs if r.data.tags.get(tags.RUN_TYPE) == "eval"]
    keep: set[str] = set()
    for train in runs:
        if train.data.tags.get(tags.RUN_TYPE) != "train":
            continue
        covered: set[str] = set()
        for ev in tags.deployed_evaluations(train, evals):
            envs = set(json.loads(ev.data.tags.get(tags.ENVS, "[]")))
            if envs - covered:
                keep.add(ev.info.run_id)
                covered |= envs
    return keep


def _ancestors_present(run: Run, chosen: dict[str, Run]) -> bool:
    parent = run.data.tags.get(tags.PARENT)
    while parent:
        if parent not in chosen:
            return False
        parent = chosen[parent].data.tags.get(tags.PARENT)
    return True


def _add_run(
    store: Store, writer: BundleWriter, run: Run, full: bool, scratch: Path, origins: dict[str, str]
) -> None:
    from prsa_cli.agents import checkpoint as ckpt

    native = run.info.run_id
    run_id = origins[native]  # the id inside the bundle
    files: list[str] = []
    tensors: list[str] = []
    packed_files: list[str] = []
    root = _artifact_root(store, run, scratch)
    artifacts = [] if root is None else [(p, p.relative_to(root).as_posix()) for p in root.rglob("*")]
    for path, rel in sorted(a for a in artifacts if a[0].is_file()):
        if rel.endswith(".pt"):
            if rel != tags.MODEL_ARTIFACT and not full:
                continue  # milestone policies travel with --full only
            payload = ckpt.load_checkpoint(path)
            writer.add(
                run_member(run_id, "tensors", rel + TENSOR_SUFFIX),
                tensor_file_bytes(payload if full else ckpt.policy_only(payload)),
            )
            tensors.append(rel)
        elif rel.endswith(".png") and not full:
            continue  # evaluation figures: drawn again from the trajectories by prsa figure
        elif rel.startswith("trajectories/") and (packed := pack_trajectories(path.read_bytes())):
            writer.add(run_member(run_id, "packed", rel + TENSOR_SUFFIX), packed)
            packed_files.append(rel)
        else:
            writer.add(run_member(run_id, "artifacts", rel), path.read_bytes())
            files.append(rel)
    local = []
    if full and run.data.tags.get(tags.RUN_TYPE) == "train":
        newest = ckpt.latest_checkpoint(local_dir(native) / "checkpoints")
        if newest is not None:
            writer.add(
                run_member(run_id, "local", newest.name + TENSOR_SUFFIX),
                tensor_file_bytes(ckpt.load_checkpoint(newest)),
            )
            local.append(newest.name)
    history = {
        key: [(m.step, m.timestamp, m.value) for m in store.client.get_metric_history(native, key)]
        for key in run.data.metrics
    }
    writer.add_json(run_member(run_id, "metrics.json"), metrics_doc(history))
    doc = BundleRun(
        run_id=run_id,
        experiment=run.data.tags.get(tags.EXPERIMENT)
        or store.client.get_experiment(run.info.experiment_id).name,
        status=run.info.status,
        start_time=run.info.start_time,
        end_time=run.info.end_time,
        tags=_exported_tags(run, origins),
        params=dict(run.data.params),
        artifacts=files,
        tensor_artifacts=tensors,
        local_checkpoints=local,
        packed_artifacts=packed_files,
    )
    writer.add_json(run_member(run_id, "run.json"), doc.model_dump(mode="json"))


def _exported_tags(run: Run, origins: dict[str, str]) -> dict[str, str]:
    """The run's tags as they travel: links to other runs by their original ids, and without the
    provenance tags an import adds (the bundle id says where the run came from)."""
    out = {
        k: v
        for k, v in run.data.tags.items()
        if not k.startswith("mlflow.log-model") and k not in (tags.BUNDLE_ORIGIN, tags.BUNDLE_SOURCE)
    }
    for key in (tags.PARENT, tags.SOURCE_RUN):
        if key in out:
            out[key] = origins.get(out[key], out[key])
    return out


def _artifact_root(store: Store, run: Run, scratch: Path) -> Path | None:
    local = store.artifact_dir(run)
    if local is not None:
        return local if local.is_dir() else None
    scratch.mkdir(parents=True, exist_ok=True)
    try:
        return Path(str(store.client.download_artifacts(run.info.run_id, "", str(scratch))))
    except Exception:  # a run without artifacts
        return None


# =========================================================================== import
def import_bundles(paths: Sequence[Path]) -> list[ImportReport]:
    """Import every bundle of ``paths`` into the current store; all are checked before any write."""
    with tempfile.TemporaryDirectory(prefix="prsa-import-") as tmp:
        bundles = [read_bundle(p, Path(tmp) / str(i)) for i, p in enumerate(paths)]
        for bundle in bundles:  # decode every tensor file now: a bad one refuses before a write
            for run in bundle.runs.values():
                for member in _tensor_members(run):
                    read_tensor_file(bundle.member(member), f"{bundle.path}: {member}")
                for rel in run.packed_artifacts:
                    member = run_member(run.run_id, "packed", rel + TENSOR_SUFFIX)
                    unpack_trajectories(bundle.member(member).read_bytes(), f"{bundle.path}: {member}")
        store = Store.open(create=True)
        return [_import_one(store, bundle) for bundle in bundles]


def _tensor_members(run: BundleRun) -> list[str]:
    return [run_member(run.run_id, "tensors", a + TENSOR_SUFFIX) for a in run.tensor_artifacts] + [
        run_member(run.run_id, "local", c + TENSOR_SUFFIX) for c in run.local_checkpoints
    ]


def _import_one(store: Store, bundle: Bundle) -> ImportReport:
    report = ImportReport(bundle.path)
    created: list[str] = []
    try:
        for run in _parents_first(bundle.runs.values()):
            exp_id = store.ensure_experiment(run.experiment)
            existing = _already_there(store, exp_id, run)
            if existing is not None:
                report.id_map[run.run_id] = existing
                report.already_there += 1
                continue
            new_id = _create_run(store, exp_id, bundle, run, report.id_map, created)
            report.id_map[run.run_id] = new_id
            kind = run.tags.get(tags.RUN_TYPE, "other")
            report.imported[kind] = report.imported.get(kind, 0) + 1
    except BaseException:
        for run_id in created:  # no half-imported bundle stays behind
            with contextlib.suppress(Exception):
                store.client.delete_run(run_id)
            shutil.rmtree(local_dir(run_id), ignore_errors=True)
        raise
    return report


def _parents_first(runs: Iterable[BundleRun]) -> list[BundleRun]:
    by_id = {r.run_id: r for r in runs}

    def depth(run: BundleRun) -> int:
        n, parent = 0, run.tags.get(tags.PARENT)
        while parent in by_id and n < len(by_id):
            n, parent = n + 1, by_id[parent].tags.get(tags.PARENT)
        return n

    return sorted(by_id.values(), key=lambda r: (depth(r), r.start_time or 0, r.run_id))


def origin_of(run: BundleRun) -> str:
    return run.tags.get(tags.BUNDLE_ORIGIN, run.run_id)


def _already_there(store: Store, exp_id: str, run: BundleRun) -> str | None:
    origin = origin_of(run)
    try:
        same = store.client.get_run(origin)
        if same.info.lifecycle_stage == "active" and same.info.experiment_id == exp_id:
            return origin  # exported from this very store
    except Exception:
        pass
    query = f"tags.`{tags.BUNDLE_ORIGIN}` = '{origin}'"
    if run.tags.get(tags.RUN_TYPE) == "config" and run.tags.get(tags.CONFIG_HASH):
        config_hash = run.tags[tags.CONFIG_HASH]
        query = f"tags.`{tags.CONFIG_HASH}` = '{config_hash}' and tags.`{tags.RUN_TYPE}` = 'config'"
    found = store.client.search_runs([exp_id], filter_string=query, max_results=1)
    return str(found[0].info.run_id) if found else None


def _create_run(
    store: Store, exp_id: str, bundle: Bundle, run: BundleRun, id_map: dict[str, str], created: list[str]
) -> str:
    from mlflow.entities import Metric, Param, RunTag

    from prsa_cli.agents import checkpoint as ckpt

    run_tags = {k: v for k, v in run.tags.items() if k != tags.BUNDLE_ORIGIN}
    for key in (tags.PARENT, tags.SOURCE_RUN):
        if key in run_tags:
            run_tags[key] = id_map[run_tags[key]]
    new = store.client.create_run(exp_id, start_time=run.start_time, tags=run_tags)
    new_id = str(new.info.run_id)
    created.append(new_id)
    params = [Param(k, v) for k, v in sorted(run.params.items())]
    for start in range(0, len(params), _PARAM_BATCH):
        store.client.log_batch(new_id, params=params[start : start + _PARAM_BATCH])
    metrics = [
        Metric(key, value, timestamp, step)
        for key, points in read_metrics(bundle.root, run.run_id, str(bundle.path)).items()
        for step, timestamp, value in points
    ]
    for start in range(0, len(metrics), _METRIC_BATCH):
        store.client.log_batch(new_id, metrics=metrics[start : start + _METRIC_BATCH])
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
    for name in run.local_checkpoints:
        member = run_member(run.run_id, "local", name + TENSOR_SUFFIX)
        ckpt.write_file(
            local_dir(new_id) / "checkpoints" / name, read_tensor_file(bundle.member(member), member)
        )
    store.client.set_terminated(new_id, run.status, end_time=run.end_time)
    provenance = {
        tags.BUNDLE_ORIGIN: origin_of(run),
        tags.BUNDLE_SOURCE: f"{bundle.path.name} sha256:{bundle.sha256[:16]}",
    }
    store.client.log_batch(new_id, tags=[RunTag(k, v) for k, v in provenance.items()])  # last: marks it whole
    return new_id


def describe(report: ImportReport) -> dict[str, Any]:
    return {
        "bundle": str(report.bundle),
        "imported": report.imported,
        "already_there": report.already_there,
        "id_map": report.id_map,
    }
