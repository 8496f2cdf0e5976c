"""The runs of a bundle, checked before anything is written.

What MLflow or SQLite would refuse half-way through an import is refused here, whole
(each failure is an :class:`~prsa_cli.errors.InputError`, exit 2, naming the member and
the field):

- ``run.json`` of the right JSON type at every field (pydantic, strict);
- an experiment name that prsa can create (:data:`EXPERIMENT_NAME_RE`, a spec's rule);
- tag, param and metric keys that MLflow takes (:func:`mlflow_key_problem`), and values
  within its limits (:data:`MAX_TAG_VALUE_CHARS`, :data:`MAX_PARAM_VALUE_CHARS`);
- times, steps and timestamps that are integers of SQLite's signed 64 bits, and metric
  values that are finite numbers (prsa never logs a non-finite one, and MLflow would turn
  an infinity into the largest float);
- artifact paths that do not collide, and links to other runs (parent, evaluated run)
  that point inside the bundle, not at the run itself, and never in a cycle.
"""

from __future__ import annotations

import heapq
import math
import posixpath
import re
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from prsa_cli.tracking import bundle_format as bf
from prsa_cli.tracking import tags as t
from prsa_cli.tracking.bundle_json import bundle_error, load_json
from prsa_cli.tracking.filters import mlflow_filter_value

EXPERIMENT_NAME_RE = re.compile(t.NAME_RE)  # what prsa creates
# MLflow 3's limits and key rule (mlflow.utils.validation; tests/tracking compares them)
MAX_KEY_CHARS = 250  # [characters] a tag, param or metric key
MAX_PARAM_VALUE_CHARS = 6000  # [characters]
MAX_TAG_VALUE_CHARS = 8000  # [characters]
_MLFLOW_KEY_RE = re.compile(r"^[/\w.\- :]*$")
INT64_MIN = -(2**63)
_LINKS = (t.PARENT, t.SOURCE_RUN)
_FILTERED_TAGS = (t.CONFIG_HASH,)  # tag values an import searches the store for


def experiment_name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a prsa experiment, or ``None`` if it can."""
    if not name.strip():
        return "is empty or blank"
    if len(name) > 64:
        return f"is {len(name):,} characters long (the limit is 64)"
    if not EXPERIMENT_NAME_RE.match(name):
        return "must start with a letter or digit and hold only letters, digits and _ . + -"
    return None


def check_experiment_name(name: str, where: str, field: str) -> None:
    """Refuse (exit 2) a bundle whose ``field`` names an experiment prsa cannot create."""
    problem = experiment_name_problem(name)
    if problem:
        raise bundle_error(
            where,
            f"{field}: the experiment name {name[:80]!r} {problem}",
            "bundles written by prsa export carry the name of a spec's experiment; export it again",
        )


def mlflow_key_problem(key: str) -> str | None:
    """Why MLflow would refuse ``key`` as a tag, param or metric key, or ``None``."""
    if not key:
        return "is empty"
    if len(key) > MAX_KEY_CHARS:
        return f"is {len(key):,} characters long, over MLflow's limit of {MAX_KEY_CHARS}"
    if not _MLFLOW_KEY_RE.match(key):
        return "holds a character MLflow refuses (it takes letters, digits, _ - . : / and spaces)"
    norm = posixpath.normpath(key)
    if norm != key or norm == "." or norm.startswith(("..", "/")):
        return "is a path MLflow refuses ('.', '..', a leading, doubled or trailing '/')"
    return None


def first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    return f"field '{loc}': {err['msg']}"


# =========================================================================== one run
def read_runs(
    root: Path, manifest: bf.Manifest, where: str
) -> tuple[dict[str, bf.BundleRun], dict[str, dict[str, list[bf.Point]]]]:
    """Every run of the bundle extracted under ``root``, checked, in write order, and its metrics."""
    runs = {run_id: _read_run(root, run_id, manifest, where) for run_id in manifest.runs}
    metrics = {run_id: read_metrics(root, bf.run_member(run_id, "metrics.json"), where) for run_id in runs}
    return {run_id: runs[run_id] for run_id in write_order(runs, where)}, metrics


def _read_run(root: Path, run_id: str, manifest: bf.Manifest, where: str) -> bf.BundleRun:
    name = bf.run_member(run_id, "run.json")
    if name not in manifest.members:
        raise bundle_error(where, f"run {run_id} has no {name}")
    doc = load_json((root / name).read_bytes(), where, f"member '{name}'")
    try:
        run = bf.BundleRun.model_validate(doc)
    except ValidationError as exc:
        raise bundle_error(where, f"{name} is malformed: {first_error(exc)}") from None
    if run.run_id != run_id:
        raise bundle_error(where, f"{name} is for run {run.run_id}, not {run_id}")
    check_experiment_name(run.experiment, where, f"{name} field 'experiment'")
    _check_entries(name, "tags", run.tags, MAX_TAG_VALUE_CHARS, where)
    _check_entries(name, "params", run.params, MAX_PARAM_VALUE_CHARS, where)
    _check_tag_values(name, run, where)
    _check_members(name, run, manifest, where)
    return run


def _check_entries(member: str, field: str, entries: Mapping[str, str], limit: int, where: str) -> None:
    fix = "MLflow would refuse it half-way through the import; export the run again with prsa export"
    for key, value in entries.items():
        problem = mlflow_key_problem(key)
        if problem:
            raise bundle_error(where, f"{member} field '{field}': the key {key[:80]!r} {problem}", fix)
        if len(value) > limit:
            raise bundle_error(
                where,
                f"{member} field '{field}.{key}': the value is {len(value):,} characters, "
                f"over MLflow's limit of {limit:,}",
                fix,
            )
        if "\x00" in value:
            raise bundle_error(where, f"{member} field '{field}.{key}': the value holds a NUL character", fix)


def _check_tag_values(member: str, run: bf.BundleRun, where: str) -> None:
    """The tags an import reads: the origin is a run id, and searched-for values can be quoted."""
    origin = run.tags.get(t.BUNDLE_ORIGIN)
    if origin is not None and not bf.RUN_ID_RE.match(origin):
        raise bundle_error(
            where, f"{member} field 'tags.{t.BUNDLE_ORIGIN}': {origin[:80]!r} is not a run id (32 hex digits)"
        )
    for key in _FILTERED_TAGS:
        if key in run.tags:
            try:
                mlflow_filter_value(run.tags[key])
            except ValueError:
                raise bundle_error(
                    where,
                    f"{member} field 'tags.{key}': the value holds both quote characters or ends in a "
                    "backslash, so the store cannot be searched for it",
                ) from None


def _check_members(member: str, run: bf.BundleRun, manifest: bf.Manifest, where: str) -> None:
    """The run's artifacts are members of the bundle, land on distinct paths, and its local
    checkpoints are plain file names."""
    run_id = run.run_id
    paths = [*run.artifacts, *run.tensor_artifacts, *run.packed_artifacts]  # in the artifact folder
    clash = bf.name_clash(paths)
    if clash:
        raise bundle_error(where, f"{member}: two artifacts collide: {clash}")
    for name in run.local_checkpoints:
        if "/" in name:
            raise bundle_error(where, f"{member} field 'local_checkpoints': {name[:80]!r} is not a file name")
    needed = [bf.run_member(run_id, "metrics.json")]
    needed += [bf.run_member(run_id, "artifacts", a) for a in run.artifacts]
    needed += [bf.run_member(run_id, "tensors", a + bf.TENSOR_SUFFIX) for a in run.tensor_artifacts]
    needed += [bf.run_member(run_id, "local", c + bf.TENSOR_SUFFIX) for c in run.local_checkpoints]
    needed += [bf.run_member(run_id, "packed", a + bf.TENSOR_SUFFIX) for a in run.packed_artifacts]
    for name in needed:
        bf.check_member_name(name, where)
        if name not in manifest.members:
            raise bundle_error(
                where, f"run {run_id} names member '{name[:200]}', which the bundle does not hold"
            )


# =========================================================================== metrics
def read_metrics(root: Path, member: str, where: str) -> dict[str, list[bf.Point]]:
    """The histories of ``metrics.json`` member ``member``, every point checked."""
    doc = load_json((root / member).read_bytes(), where, f"member '{member}'")
    if not isinstance(doc, dict):
        raise bundle_error(where, f"{member} is not a JSON object")
    return {key: _series(member, key, series, where) for key, series in doc.items()}


def _series(member: str, key: str, series: Any, where: str) -> list[bf.Point]:
    problem = mlflow_key_problem(key)
    if problem:
        raise bundle_error(where, f"{member}: the metric key {key[:80]!r} {problem}")
    ok = isinstance(series, dict) and set(series) == {"step", "timestamp", "value"}
    columns = [series[c] for c in ("step", "timestamp", "value")] if ok else []
    if not ok or not all(isinstance(c, list) and len(c) == len(columns[0]) for c in columns):
        raise bundle_error(
            where, f"{member}: metric '{key}' is not three equal-length columns step, timestamp, value"
        )
    points: list[bf.Point] = []
    for i, (step, stamp, value) in enumerate(zip(*columns, strict=True)):
        if not _is_int64(step):
            raise bundle_error(
                where, f"{member}: metric '{key}' step[{i}] is {_show(step)}, not a 64-bit integer"
            )
        if not _is_int64(stamp) or stamp < 0:
            raise bundle_error(
                where, f"{member}: metric '{key}' timestamp[{i}] is {_show(stamp)}, not a 64-bit integer >= 0"
            )
        if type(value) not in (int, float) or not math.isfinite(value):
            raise bundle_error(
                where, f"{member}: metric '{key}' value[{i}] is {_show(value)}, not a finite number"
            )
        points.append((step, stamp, float(value)))
    if len(set(points)) != len(points):
        raise bundle_error(where, f"{member}: metric '{key}' holds the same point twice")
    return points


def _is_int64(x: Any) -> bool:
    return type(x) is int and INT64_MIN <= x <= bf.INT64_MAX


def _show(x: Any) -> str:
    text = repr(x)
    return text if len(text) <= 40 else f"{text[:37]}..."


# =========================================================================== links
def write_order(runs: Mapping[str, bf.BundleRun], where: str) -> list[str]:
    """The run ids, each after the runs it links to (parent, evaluated run).

    Among the runs ready at each point, the one first by (depth below its configuration run,
    start time, id) goes first: for a bundle from ``prsa export`` that is the order of those
    keys alone. A link outside the bundle, to the run itself, or in a cycle is refused."""
    deps: dict[str, set[str]] = {}
    for run_id, run in runs.items():
        deps[run_id] = set()
        for key in _LINKS:
            target = run.tags.get(key)
            if target is None:
                continue
            if target == run_id:
                raise bundle_error(where, f"run {run_id} points ({key}) at itself")
            if target not in runs:
                raise bundle_error(
                    where, f"run {run_id} points ({key}) at run {target[:64]}, which the bundle does not hold"
                )
            deps[run_id].add(target)
    depth = _parent_depths(runs)
    order_key = {run_id: (depth[run_id], run.start_time or 0, run_id) for run_id, run in runs.items()}
    users: dict[str, list[str]] = defaultdict(list)
    for run_id, targets in deps.items():
        for target in targets:
            users[target].append(run_id)
    ready = [order_key[r] for r, targets in deps.items() if not targets]
    heapq.heapify(ready)
    order: list[str] = []
    while ready:
        run_id = heapq.heappop(ready)[2]
        order.append(run_id)
        for user in users[run_id]:
            deps[user].discard(run_id)
            if not deps[user]:
                heapq.heappush(ready, order_key[user])
    if len(order) < len(runs):
        cycle = sorted(set(runs) - set(order))
        raise bundle_error(
            where,
            f"runs {', '.join(cycle[:4])}{' ...' if len(cycle) > 4 else ''} link to each other in a cycle",
        )
    return order


def _parent_depths(runs: Mapping[str, bf.BundleRun]) -> dict[str, int]:
    """How many parents above each run (finite even on a cycle, which write_order refuses)."""
    depth: dict[str, int] = {}
    for run_id in runs:
        chain: list[str] = []
        node: str | None = run_id
        while node is not None and node not in depth and len(chain) <= len(runs):
            chain.append(node)
            node = runs[node].tags.get(t.PARENT)
        base = depth.get(node, 0) if node is not None else -1
        for i, member in enumerate(reversed(chain)):
            depth.setdefault(member, base + 1 + i)
    return depth
