"""``prsa export``: tracked runs as a file that travels with the repository.

Export reads one MLflow experiment (or some of its configurations or runs) and writes
a bundle (:mod:`.bundle_format`): every selected run with its parents (configuration
runs) and its evaluation runs, their status, start and end times, tags, params,
metric histories and artifacts. The final policy ``model/final.pt`` travels as the
actor alone (what evaluation needs); ``--full`` keeps the whole agent (critics,
optimizers), the milestone policies, the newest local checkpoint with its replay
buffer (so an imported run can also be resumed) and the evaluation figures (PNG),
which are otherwise left out: ``prsa figure`` draws them again from the trajectories.

``prsa import`` (:mod:`.bundle_import`) writes them into another store, checked whole first.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.errors import InputError, input_error
from prsa_cli.tracking import runs as run_queries
from prsa_cli.tracking import tags
from prsa_cli.tracking.bundle_checks import experiment_name_problem
from prsa_cli.tracking.bundle_format import (
    TENSOR_SUFFIX,
    BundleRun,
    BundleWriter,
    metrics_doc,
    pack_trajectories,
    run_member,
    tensor_file_bytes,
)
from prsa_cli.tracking.records import EvalRun, TrainRun, record_of
from prsa_cli.tracking.store import Store, local_dir
from prsa_cli.tracking.tags import TERMINAL, RunType

if TYPE_CHECKING:
    from mlflow.entities import Experiment, Run


@dataclass
class ExportReport:
    path: Path
    experiment: str
    runs: dict[str, int]  # run type -> count
    skipped_unfinished: list[str]
    bytes: int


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
    store, exp = _open_experiment(experiment)
    chosen, unfinished = _finished_selection(store, exp.experiment_id, experiment, configurations, run_ids)
    if newest_evals:
        keep = newest_evaluations(chosen.values())
        chosen = {
            k: r for k, r in chosen.items() if r.data.tags.get(tags.RUN_TYPE) != RunType.EVAL or k in keep
        }
    if not chosen:
        raise InputError(
            f"--exp {experiment}: no finished run to export"
            + (f" ({len(unfinished)} still running or stale)" if unfinished else "")
            + ". Fix: wait for the runs to end, or check --config / --run (see prsa runs)."
        )
    out = _bundle_path(out, experiment, configurations)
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


def _open_experiment(experiment: str) -> tuple[Store, Experiment]:
    """The store and experiment ``--exp`` names, checked to be a valid name that the store holds."""
    problem = experiment_name_problem(experiment)
    if problem:
        raise input_error(
            "--exp",
            None,
            f"the experiment name {experiment[:80]!r} {problem}",
            "name an experiment of prsa runs",
        )
    store = Store.open(create=False)
    exp = store.experiment(experiment)
    if exp is None:
        names = ", ".join(sorted(e.name for e in store.prsa_experiments())) or "none"
        raise InputError(
            f"--exp {experiment}: the tracking store {store.uri} has no such experiment (it has: {names}). "
            "Fix: name an experiment that has runs (see prsa runs)."
        )
    return store, exp


def _finished_selection(
    store: Store, experiment_id: str, experiment: str, configurations: Sequence[str], run_ids: Sequence[str]
) -> tuple[dict[str, Run], list[Run]]:
    """The selected runs that ended, with all their ancestors, and the selected runs still running."""
    everything = _experiment_runs(store, experiment_id)
    chosen = _select(store, everything, experiment, configurations, run_ids)
    unfinished = [r for r in chosen.values() if r.info.status not in TERMINAL]
    for run in unfinished:  # an unfinished run and what hangs below it stay behind
        chosen.pop(run.info.run_id, None)
    return {k: r for k, r in chosen.items() if _ancestors_present(r, chosen)}, unfinished


def _bundle_path(out: Path, experiment: str, configurations: Sequence[str]) -> Path:
    if out.is_dir():
        suffix = "-" + "-".join(configurations) if configurations else ""
        return out / f"{experiment}{suffix}.zip"
    if out.suffix != ".zip":
        raise InputError(
            f"{out}: a bundle is written as a .zip file, or into an existing folder. "
            f"Fix: name it {out.with_suffix('.zip').name}, or create the folder first."
        )
    return out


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
        found = run_queries.get_run(store, raw)
        if found.run_id not in everything:
            raise InputError(
                f"--run {raw}: run {found.run_id} belongs to another experiment, not {experiment}. "
                "Fix: export it with that experiment's --exp."
            )
        chosen[found.run_id] = everything[found.run_id]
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

    As :func:`prsa_cli.reporting.eval_sets.collect_eval_sets` reads them: of each training run's
    :func:`~prsa_cli.tracking.runs.deployed_evaluations`, each one that is the newest to cover
    some env. Older evaluations of the same envs,
    killed ones and those of another deployment (``prsa eval --shield on`` of a plain
    configuration) are what a table never shows.
    """
    records = [record_of(r) for r in runs]
    evals = [r for r in records if isinstance(r, EvalRun)]
    keep: set[str] = set()
    for train in records:
        if not isinstance(train, TrainRun):
            continue
        covered: set[str] = set()
        for ev in run_queries.deployed_evaluations(train, evals):
            envs = set(ev.env_labels)
            if envs - covered:
                keep.add(ev.run_id)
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
    if full and run.data.tags.get(tags.RUN_TYPE) == RunType.TRAIN:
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
        tags=_exported_tags(run, origins, _policy_origin(store, run)),
        params=dict(run.data.params),
        artifacts=files,
        tensor_artifacts=tensors,
        local_checkpoints=local,
        packed_artifacts=packed_files,
    )
    writer.add_json(run_member(run_id, "run.json"), doc.model_dump(mode="json"))


def _policy_origin(store: Store, run: Run) -> str | None:
    """The original id of the run a reused run took its policy from (``prsa.policy_from``): that
    run is in another experiment, so outside the bundle, and may itself be an imported copy."""
    source = run.data.tags.get(tags.POLICY_FROM)
    if not source:
        return None
    try:
        found = store.client.get_run(source)
    except Exception:  # not in this store (already an original id from elsewhere): keep it
        return source
    return str(found.data.tags.get(tags.BUNDLE_ORIGIN, source))


def _exported_tags(run: Run, origins: dict[str, str], policy_origin: str | None = None) -> dict[str, str]:
    """The run's tags as they travel: links to other runs by their original ids (the policy's
    source too, so that a fresh store finds it by ``prsa.bundle.origin_run``), and without the
    provenance tags an import adds (the bundle id says where the run came from)."""
    out = {
        k: v
        for k, v in run.data.tags.items()
        if not k.startswith("mlflow.log-model") and k not in (tags.BUNDLE_ORIGIN, tags.BUNDLE_SOURCE)
    }
    for key in (tags.PARENT, tags.SOURCE_RUN):
        if key in out:
            out[key] = origins.get(out[key], out[key])
    if policy_origin is not None:
        out[tags.POLICY_FROM] = policy_origin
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
