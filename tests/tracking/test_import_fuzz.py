"""Seeded mutations of a small committed bundle: each one imports cleanly or is refused whole.

Every mutation of ``small_bundle`` (conftest: three runs of ``table5-movebase`` and a
tensor file) is imported with ``prsa import`` into a fresh store that already holds one
run. It must exit 0 (every run of the bundle in the store) or 2, never show a traceback or
raise, and on exit 2 leave every file of the store (the SQLite database included) byte for
byte as it was. The kinds are the ways a fuzz once broke the import (issue 32): byte flips,
truncation, JSON depth bombs, huge integers, non-finite numbers, unknown dtypes, wrong JSON
types, long names, zip structure tricks, parent links, MLflow keys, quotes in values that
reach a search filter, and experiment names. The counts per kind are printed (``-s``).
"""

from __future__ import annotations

import json
import shutil
import stat
import warnings
import zipfile
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from prsa_cli.tracking import bundle_format as bf
from tests.tracking.conftest import (
    CONFIG_RUN,
    EVAL_RUN,
    KEPT_RUNS,
    MODEL,
    TRAIN_RUN,
    Members,
    dumps_raw,
    join_safetensors,
    nested,
    patch_flags,
    put_run_doc,
    read_members,
    run_doc,
    run_import,
    split_safetensors,
    store_state,
    write_bundle,
)

SEED = 20260032
MUTATIONS = 260
TENSOR = bf.run_member(TRAIN_RUN, "tensors", MODEL + bf.TENSOR_SUFFIX)
PACKED = bf.run_member(EVAL_RUN, "packed", "trajectories/RE1.json" + bf.TENSOR_SUFFIX)
METRICS = bf.run_member(EVAL_RUN, "metrics.json")
RECORDS = bf.run_member(EVAL_RUN, "artifacts", "records/RE1.json")
RAW = "@RAW@"  # a placeholder string replaced by a literal JSON text (dumps_raw)

Rng = np.random.Generator
Mutation = Callable[[Rng, Members, Path], Path]


def _pick(rng: Rng, options: list[Any]) -> Any:
    return options[int(rng.integers(len(options)))]


def _edit_run(members: Members, run_id: str, edit: Callable[[dict[str, Any]], None], raw: str = "") -> None:
    doc = run_doc(members, run_id)
    edit(doc)
    put_run_doc(members, run_id, doc, {RAW: raw} if raw else None)


def _edit_metrics(members: Members, column: str, value: Any, raw: str = "") -> None:
    doc = json.loads(members[METRICS])
    doc[sorted(doc)[0]][column][0] = value
    members[METRICS] = dumps_raw(doc, {RAW: raw} if raw else None)


def _edit_skeleton(members: Members, member: str, edit: Callable[[Any], Any], raw: str = "") -> None:
    header, body = split_safetensors(members[member])
    doc = json.loads(header["__metadata__"][bf.TREE_METADATA_KEY])
    text = dumps_raw(edit(doc), {RAW: raw} if raw else None).decode()
    header["__metadata__"][bf.TREE_METADATA_KEY] = text
    members[member] = join_safetensors(header, body)


def _number_target(rng: Rng, members: Members, literal: str) -> None:
    """Put the JSON number ``literal`` into a field that holds a number."""
    target = _pick(rng, ["step", "timestamp", "value", "start_time", "end_time", "skeleton", "records"])
    if target in ("step", "timestamp", "value"):
        _edit_metrics(members, target, RAW, literal)
    elif target in ("start_time", "end_time"):
        _edit_run(members, _pick(rng, list(KEPT_RUNS)), lambda d: d.__setitem__(target, RAW), literal)
    elif target == "skeleton":
        _edit_skeleton(members, TENSOR, lambda d: {**d, "step": RAW}, literal)
    else:
        members[RECORDS] = dumps_raw({"episodes": RAW}, {RAW: literal})


# =========================================================================== the kinds
def byte_flip(rng: Rng, members: Members, out: Path) -> Path:
    data = bytearray(write_bundle(members, out).read_bytes())
    for pos in rng.integers(0, len(data), size=int(rng.integers(1, 5))):
        data[int(pos)] ^= 1 << int(rng.integers(8))
    out.write_bytes(bytes(data))
    return out


def truncate(rng: Rng, members: Members, out: Path) -> Path:
    data = write_bundle(members, out).read_bytes()
    out.write_bytes(data[: int(rng.integers(0, len(data)))])
    return out


def json_depth(rng: Rng, members: Members, out: Path) -> Path:
    depth = int(_pick(rng, [60, 65, 200, 999, 1000, 5000]))
    target = _pick(rng, ["run", "metrics", "records", "manifest", "skeleton", "episodes"])
    if target == "run":
        _edit_run(members, _pick(rng, list(KEPT_RUNS)), lambda d: d.__setitem__("params", RAW), nested(depth))
    elif target == "metrics":
        _edit_metrics(members, "value", RAW, nested(depth))
    elif target == "records":
        members[RECORDS] = nested(depth).encode()
    elif target == "manifest":
        doc = json.loads(members["manifest.json"])
        doc["created_utc"] = RAW
        members["manifest.json"] = dumps_raw(doc, {RAW: nested(depth)})
    elif target == "skeleton":
        _edit_skeleton(members, TENSOR, lambda d: {**d, "deep": RAW}, nested(depth))
    else:
        _edit_skeleton(members, PACKED, lambda d: {**d, "episodes": RAW}, nested(depth))
    return write_bundle(members, out, relist=target != "manifest")


def huge_int(rng: Rng, members: Members, out: Path) -> Path:
    literal = _pick(
        rng, ["9" * 5000, "9" * 4301, str(2**63), str(2**64), str(-(2**63) - 1), str(2**63 - 1), "-1"]
    )
    _number_target(rng, members, literal)
    return write_bundle(members, out)


def non_finite(rng: Rng, members: Members, out: Path) -> Path:
    _number_target(rng, members, _pick(rng, ["Infinity", "-Infinity", "NaN", "1e400", "-1e400", "1.5"]))
    return write_bundle(members, out)


def bad_dtype(rng: Rng, members: Members, out: Path) -> Path:
    member = _pick(rng, [TENSOR, PACKED])
    header, body = split_safetensors(members[member])
    name = _pick(rng, sorted(k for k in header if k != "__metadata__"))
    header[name]["dtype"] = _pick(rng, ["BF16", "F8_E5M2", "F8_E4M3", "C64", "I4", "", "f32", "F32"])
    members[member] = join_safetensors(header, body)
    return write_bundle(members, out)


_WRONG = [None, True, 0, -1, 1.5, "text", [], {}, [1, "a"], {"a": 1}]


def wrong_type(rng: Rng, members: Members, out: Path) -> Path:
    value = _pick(rng, _WRONG)
    target = _pick(
        rng, ["run-field", "tag", "param", "member-list", "metrics", "episodes", "skeleton", "manifest"]
    )
    run_id = _pick(rng, list(KEPT_RUNS))
    if target == "run-field":
        field = _pick(rng, sorted(run_doc(members, run_id)))
        _edit_run(members, run_id, lambda d: d.__setitem__(field, value))
    elif target in ("tag", "param"):
        key = "tags" if target == "tag" else "params"
        _edit_run(members, run_id, lambda d: d[key].__setitem__(_pick(rng, sorted(d[key]) or ["k"]), value))
    elif target == "member-list":
        _edit_run(members, EVAL_RUN, lambda d: d.__setitem__("artifacts", [*d["artifacts"][:-1], value]))
    elif target == "metrics":
        _edit_metrics(members, _pick(rng, ["step", "timestamp", "value"]), value)
    elif target == "episodes":
        _edit_skeleton(
            members, PACKED, lambda d: {**d, "episodes": _pick(rng, [value, [value], d["episodes"]])}
        )
    elif target == "skeleton":
        marker = _pick(rng, ["__tuple__", "__items__", "__tensor__", "__odd"])
        _edit_skeleton(
            members, TENSOR, lambda d: {**d, "x": {marker: _pick(rng, [value, [value], [[value, 1]]])}}
        )
    else:
        doc = json.loads(members["manifest.json"])
        doc[_pick(rng, ["full", "runs", "experiments", "prsa_version", "members"])] = value
        members["manifest.json"] = json.dumps(doc).encode()
    return write_bundle(members, out, relist=target != "manifest")


def _add_artifact(members: Members, rel: str, data: bytes = b"x\n") -> None:
    members[bf.run_member(TRAIN_RUN, "artifacts", rel)] = data
    _edit_run(members, TRAIN_RUN, lambda d: d.__setitem__("artifacts", [*d["artifacts"], rel]))


def long_name(rng: Rng, members: Members, out: Path) -> Path:
    n = int(_pick(rng, [200, 250, 251, 256, 300, 500, 6001, 8001]))
    target = _pick(
        rng, ["component", "depth", "metric-key", "tag-key", "param-value", "tag-value", "experiment"]
    )
    if target == "component":
        _add_artifact(members, "a" * min(n, 400) + ".txt")
    elif target == "depth":
        _add_artifact(members, "/".join(["d"] * (n // 10)) + ".txt")
    elif target == "metric-key":
        doc = json.loads(members[METRICS])
        doc["k" * min(n, 400)] = doc[sorted(doc)[0]]
        members[METRICS] = json.dumps(doc).encode()
    elif target == "tag-key":
        _edit_run(members, EVAL_RUN, lambda d: d["tags"].__setitem__("k" * min(n, 400), "v"))
    elif target == "param-value":
        _edit_run(members, EVAL_RUN, lambda d: d["params"].__setitem__("p", "v" * n))
    elif target == "tag-value":
        _edit_run(members, EVAL_RUN, lambda d: d["tags"].__setitem__("t", "v" * n))
    else:
        for run_id in KEPT_RUNS:
            _edit_run(members, run_id, lambda d: d.__setitem__("experiment", "e" * min(n, 600)))
    return write_bundle(members, out)


def zip_trick(rng: Rng, members: Members, out: Path) -> Path:
    trick = _pick(
        rng,
        ["file-and-folder", "case", "duplicate", "flag", "symlink", "folder-entry", "absolute", "dotdot",
         "backslash", "bzip2", "stored", "unlisted", "no-manifest", "prefix"],
    )  # fmt: skip
    summary = bf.run_member(EVAL_RUN, "artifacts", "summary.md")
    if trick == "file-and-folder":
        _add_artifact(members, "spec.json/inner.json", b"{}")
    elif trick == "case":
        _add_artifact(members, "Spec.json", b"{}")
    elif trick in ("absolute", "dotdot", "backslash", "unlisted"):
        name = {"absolute": "/tmp/x.json", "dotdot": "runs/../../x.json", "backslash": "runs\\x.json"}
        members[name.get(trick, "runs/extra.json")] = b"{}"
    elif trick == "no-manifest":
        write_bundle(members, out)
        members.pop("manifest.json")
        with zipfile.ZipFile(out, "w") as zf:
            for member, data in members.items():
                zf.writestr(member, data)
        return out
    write_bundle(members, out, relist=trick != "unlisted")
    if trick == "flag":
        patch_flags(out, summary, int(_pick(rng, [0x01, 0x20, 0x40, 0x2000, 0x10])))
    elif trick in ("symlink", "duplicate", "folder-entry", "bzip2", "stored"):
        _rewrite_entries(out, trick, summary)
    elif trick == "prefix":
        out.write_bytes(b"#!/bin/sh\nexit 0\n" + out.read_bytes())
    return out


def _rewrite_entries(out: Path, trick: str, target: str) -> None:
    with zipfile.ZipFile(out) as zf:
        entries = [(i, zf.read(i)) for i in zf.infolist()]
    with warnings.catch_warnings(), zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        warnings.simplefilter("ignore")
        for info, data in entries:
            if info.filename == target:
                if trick == "symlink":
                    info.external_attr = (stat.S_IFLNK | 0o777) << 16
                elif trick == "bzip2":
                    info.compress_type = zipfile.ZIP_BZIP2
                elif trick == "stored":
                    info.compress_type = zipfile.ZIP_STORED
                elif trick == "duplicate":
                    zf.writestr(info, b"other")
                else:
                    zf.writestr(zipfile.ZipInfo(target.rsplit("/", 1)[0] + "/"), b"")
            zf.writestr(info, data)


def link(rng: Rng, members: Members, out: Path) -> Path:
    variant = _pick(
        rng,
        ["self-parent", "self-source", "cycle", "missing", "source-later", "eval-under-config", "no-parent"],
    )
    parent, source = "mlflow.parentRunId", "prsa.source_run"
    if variant == "self-parent":
        _edit_run(members, TRAIN_RUN, lambda d: d["tags"].__setitem__(parent, TRAIN_RUN))
    elif variant == "self-source":
        _edit_run(members, EVAL_RUN, lambda d: d["tags"].__setitem__(source, EVAL_RUN))
    elif variant == "cycle":
        _edit_run(
            members, CONFIG_RUN, lambda d: d["tags"].__setitem__(_pick(rng, [parent, source]), EVAL_RUN)
        )
    elif variant == "missing":
        _edit_run(members, EVAL_RUN, lambda d: d["tags"].__setitem__(_pick(rng, [parent, source]), "0" * 32))
    elif variant in ("source-later", "eval-under-config"):  # valid: the evaluation starts before its source
        _edit_run(members, EVAL_RUN, lambda d: d.update(start_time=1, tags={**d["tags"], parent: CONFIG_RUN}))
    else:
        _edit_run(members, TRAIN_RUN, lambda d: d["tags"].pop(parent))
    return write_bundle(members, out)


def bad_key(rng: Rng, members: Members, out: Path) -> Path:
    keys = ["bad!key", "it's", "../up", "/abs", "a//b", "", "trail/", "tab\tkey", "new\nline", "a`b"]
    key = _pick(rng, [*keys, "ok key", "é", "a:b"])
    target = _pick(rng, ["tags", "params", "metric"])
    if target == "metric":
        doc = json.loads(members[METRICS])
        doc[key] = doc[sorted(doc)[0]]
        members[METRICS] = json.dumps(doc).encode()
    else:
        _edit_run(members, _pick(rng, list(KEPT_RUNS)), lambda d: d[target].__setitem__(key, "1"))
    return write_bundle(members, out)


def quote(rng: Rng, members: Members, out: Path) -> Path:
    value = _pick(
        rng, ["it's", 'say "hi"', "both ' and \"", "ends\\", "'; DROP TABLE runs; --", "\\'", "x' or '1'='1"]
    )
    target = _pick(
        rng, ["prsa.config_hash", "prsa.bundle.origin_run", "mlflow.runName", "prsa.label", "param"]
    )
    if target == "param":
        _edit_run(members, EVAL_RUN, lambda d: d["params"].__setitem__("episodes", value))
    else:
        _edit_run(members, CONFIG_RUN, lambda d: d["tags"].__setitem__(target, value))
    return write_bundle(members, out)


def experiment_name(rng: Rng, members: Members, out: Path) -> Path:
    name = _pick(
        rng,
        [" ", "", "\t", "a" * 500, "a" * 65, "a" * 64, "x/y", "é", "-x", "ok.name", "with space", "a\x00b"],
    )
    where = _pick(rng, ["one-run", "all-runs", "manifest"])
    if where == "manifest":
        doc = json.loads(members["manifest.json"])
        doc["experiments"] = [name]
        members["manifest.json"] = json.dumps(doc).encode()
    for run_id in {"one-run": [EVAL_RUN], "all-runs": list(KEPT_RUNS)}.get(where, []):
        _edit_run(members, run_id, lambda d: d.__setitem__("experiment", name))
    return write_bundle(members, out)


KINDS: dict[str, Mutation] = {
    "byte-flip": byte_flip,
    "truncate": truncate,
    "json-depth": json_depth,
    "huge-int": huge_int,
    "non-finite": non_finite,
    "bad-dtype": bad_dtype,
    "wrong-type": wrong_type,
    "long-name": long_name,
    "zip-trick": zip_trick,
    "link": link,
    "bad-key": bad_key,
    "quote": quote,
    "experiment-name": experiment_name,
}


# =========================================================================== the test
def _check_one(bundle: Path, runs: Path, before: dict[str, str], label: str) -> int:
    code, output, exc = run_import(bundle)
    assert exc is None, f"{label}: raised {exc!r}"
    assert code in (0, 2), f"{label}: exit {code}: {output}"
    assert "Traceback" not in output, f"{label}: {output}"
    if code == 2:
        assert store_state(runs) == before, f"{label}: refused, but the store changed: {output}"
        assert "refused whole" in " ".join(output.split()) or "no such file" in output, f"{label}: {output}"
    else:
        report = json.loads(output)["bundles"][0]
        with zipfile.ZipFile(bundle) as zf:
            expected = len(json.loads(zf.read("manifest.json"))["runs"])
        assert sum(report["imported"].values()) + report["already_there"] == expected, f"{label}: {report}"
    return code


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_seeded_mutations_import_cleanly_or_are_refused_leaving_the_store_as_it_was(
    small_bundle: Path, fresh_store: Callable[[Path], Path], scratch: Path
) -> None:
    pristine = read_members(small_bundle)
    counts: Counter[tuple[str, int]] = Counter()
    names = list(KINDS)
    for i in range(MUTATIONS):
        kind = names[i % len(names)]
        rng = np.random.default_rng([SEED, i])
        folder = scratch / f"fuzz-{i}"
        folder.mkdir()
        try:
            bundle = KINDS[kind](rng, dict(pristine), folder / "mutated.zip")
            runs = fresh_store(folder / "runs")
            counts[kind, _check_one(bundle, runs, store_state(runs), f"mutation {i} ({kind})")] += 1
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    print(f"\n{MUTATIONS} mutations (seed {SEED}): kind, accepted (exit 0), refused (exit 2)")
    for kind in names:
        print(f"  {kind:16s} {counts[kind, 0]:4d} {counts[kind, 2]:4d}")
    accepted, refused = sum(counts[k, 0] for k in names), sum(counts[k, 2] for k in names)
    print(f"  {'total':16s} {accepted:4d} {refused:4d}")
    assert accepted + refused == MUTATIONS >= 200
    hostile = [k for k in names if k not in ("quote", "link")]
    assert all(counts[k, 2] > 0 for k in hostile), counts  # each hostile kind really hit a check
    assert accepted > 0  # and valid mutations (a quote in a label, a long-but-legal key) still import
