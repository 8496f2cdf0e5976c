"""The run bundle file: a zip that carries tracked runs from one store to another.

A bundle never holds code or pickles, so importing one cannot run anything: every
member is JSON, UTF-8 text, a PNG image or a safetensors file, and it is refused
whole, before anything is written, if any member breaks a rule. Layout::

    manifest.json                       format, version, runs, every member's size and sha256
    runs/<run id>/run.json              status, start/end times, tags, params, member lists
    runs/<run id>/metrics.json          metric histories: {key: {step: [], timestamp: [], value: []}}
    runs/<run id>/artifacts/<path>      the run's artifacts (specs, records, trajectories, ...)
    runs/<run id>/tensors/<path>.st     a torch checkpoint artifact (``model/final.pt``, ...),
                                        re-encoded as safetensors: tensors + a JSON skeleton
    runs/<run id>/local/<name>.st       with ``--full``: the newest resumable checkpoint
    runs/<run id>/packed/<path>.st      a trajectories JSON artifact, packed: the paths as
                                        delta-coded integer millimetres (6x smaller), unpacked
                                        on import to the very same bytes (checked on export)

This module holds the layout, its pydantic models and the writer; the safetensors members
are :mod:`.bundle_tensors`; reading a bundle checks every rule, in :mod:`.bundle_read`
(the zip and its members) and :mod:`.bundle_checks` (the runs: MLflow's key rules, names,
64-bit integers, finite metrics, parent links).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from prsa_cli.tracking.bundle_json import bundle_error
from prsa_cli.tracking.bundle_tensors import (
    TREE_METADATA_KEY,
    decode_tree,
    encode_tree,
    pack_trajectories,
    read_tensor_bytes,
    read_tensor_file,
    tensor_file_bytes,
    unpack_trajectories,
)

__all__ = [
    "TREE_METADATA_KEY",
    "Bundle",
    "BundleRun",
    "BundleWriter",
    "Manifest",
    "check_member_name",
    "decode_tree",
    "encode_tree",
    "metrics_doc",
    "name_clash",
    "pack_trajectories",
    "read_tensor_bytes",
    "read_tensor_file",
    "run_member",
    "tensor_file_bytes",
    "unpack_trajectories",
]

BUNDLE_FORMAT: Literal["prsa-bundle"] = "prsa-bundle"
BUNDLE_VERSION = 1
MAX_MEMBER_BYTES = 1 << 30  # [bytes] one member (a --full replay buffer is the largest)
MAX_TOTAL_BYTES = 4 << 30  # [bytes] a whole bundle, uncompressed
MAX_MEMBERS = 100_000  # zip entries, folders included
MAX_RUNS = 10_000  # runs in one bundle
MAX_NAME_CHARS = 512  # [characters] a member name
MAX_COMPONENT_CHARS = 200  # [characters] one folder or file name (filesystems allow 255 bytes)
MAX_DEPTH = 24  # folders in a member name
INT64_MAX = 2**63 - 1  # SQLite's (and MLflow's "long") integers are signed 64-bit
TENSOR_SUFFIX = ".st"  # a safetensors member
TEXT_SUFFIXES = (".json", ".csv", ".md", ".toml", ".txt", ".tex")
ALLOWED_SUFFIXES = (*TEXT_SUFFIXES, ".png", TENSOR_SUFFIX)
RUN_ID_RE = re.compile(r"^[0-9a-f]{32}$")
_MEMBER_RE = re.compile(r"^[A-Za-z0-9_.@=+\-]+(/[A-Za-z0-9_.@=+\-]+)*$")
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)  # zip timestamps: the same runs give the same bytes
Status = Literal["FINISHED", "KILLED", "FAILED"]


class _Strict(BaseModel):
    # strict: JSON types are taken as they are (no "1" for 1, no 1.0 or true for an integer)
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class MemberInfo(_Strict):
    size: int = Field(ge=0)
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")


class Manifest(_Strict):
    format: Literal["prsa-bundle"]
    version: int
    created_utc: str
    prsa_version: str  # of the exporter (each run's own tags keep the commit it was trained at)
    full: bool
    experiments: list[str]
    runs: list[str]
    members: dict[str, MemberInfo]


class BundleRun(_Strict):
    """``runs/<id>/run.json``: one run as the source store had it."""

    run_id: str = Field(pattern=RUN_ID_RE.pattern)
    experiment: str  # checked by bundle_checks.check_experiment_name (a clearer message)
    status: Status
    start_time: int | None = Field(default=None, ge=0, le=INT64_MAX)  # [ms since the epoch]
    end_time: int | None = Field(default=None, ge=0, le=INT64_MAX)  # [ms since the epoch]
    tags: dict[str, str]
    params: dict[str, str]
    artifacts: list[str]  # artifact paths carried as files
    tensor_artifacts: list[str]  # artifact paths (torch checkpoints) carried as safetensors
    local_checkpoints: list[str]  # resumable checkpoint file names (--full)
    packed_artifacts: list[str] = []  # trajectories JSON artifacts carried packed (pack_trajectories)


Point = tuple[int, int, float]  # (step, timestamp [ms], value) of one metric


@dataclass(frozen=True)
class Bundle:
    """A bundle that passed every check; its members are extracted under ``root``.

    ``runs`` is in the order they are written: every run after the runs it links to."""

    path: Path
    sha256: str
    manifest: Manifest
    runs: dict[str, BundleRun]
    metrics: dict[str, dict[str, list[Point]]]  # run id -> metric key -> points
    root: Path

    def member(self, name: str) -> Path:
        return self.root / name


def run_member(run_id: str, *parts: str) -> str:
    return "/".join(("runs", run_id, *parts))


def check_member_name(name: str, where: str) -> None:
    """Refuse a member name that could write outside the import folder, or that no filesystem
    holds (a component over :data:`MAX_COMPONENT_CHARS`)."""
    parts = name.split("/")
    if (
        len(name) > MAX_NAME_CHARS
        or not _MEMBER_RE.match(name)
        or any(part in (".", "..") for part in parts)
        or len(parts) > MAX_DEPTH + 1
    ):
        raise bundle_error(
            where,
            f"member '{name[:200]}' has an unsafe path (absolute, '..', a backslash or an odd character): "
            "it could write outside the import folder",
            "do not import this file; bundles written by prsa export never hold such paths",
        )
    longest = max(parts, key=len)
    if len(longest) > MAX_COMPONENT_CHARS:
        raise bundle_error(
            where,
            f"member '{name[:120]}...' has a path component of {len(longest)} characters "
            f"(the limit is {MAX_COMPONENT_CHARS}): no filesystem can hold it",
            "do not import this file; bundles written by prsa export never hold such paths",
        )


def name_clash(names: Iterable[str]) -> str | None:
    """How two of ``names`` (member or artifact paths) would collide on disk, or ``None``: the
    same name twice, names equal but for case (one file on macOS and Windows), or a name that is
    also the folder of another (it cannot be both)."""
    files: set[str] = set()
    folded: dict[str, str] = {}
    for name in names:
        if name in files:
            return f"'{name[:200]}' appears twice"
        files.add(name)
        other = folded.setdefault(name.casefold(), name)
        if other != name:
            return f"'{other[:200]}' and '{name[:200]}' differ only in case"
    for name in sorted(files):
        parts = name.split("/")
        for n in range(1, len(parts)):
            folder = "/".join(parts[:n])
            if folder in files:
                return f"'{folder[:200]}' is a file and also the folder of '{name[:200]}'"
    return None


def metrics_doc(history: Mapping[str, Iterable[Point]]) -> dict[str, dict[str, list[Any]]]:
    """Metric histories as the columns of ``metrics.json``."""
    doc: dict[str, dict[str, list[Any]]] = {}
    for key in sorted(history):
        points = sorted(history[key])
        doc[key] = {
            "step": [p[0] for p in points],
            "timestamp": [p[1] for p in points],
            "value": [p[2] for p in points],
        }
    return doc


class BundleWriter:
    """Collects members, then writes the zip atomically (temp file in the target folder, rename)."""

    def __init__(self) -> None:
        self._members: dict[str, bytes] = {}

    def add(self, name: str, data: bytes) -> None:
        check_member_name(name, "<export>")
        if name in self._members:
            raise ValueError(f"duplicate bundle member {name}")
        self._members[name] = data

    def add_json(self, name: str, doc: Any) -> None:
        self.add(name, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())

    def write(self, out: Path, *, experiments: list[str], runs: list[str], full: bool) -> int:
        from prsa_cli import __version__ as prsa_version

        members = {
            name: MemberInfo(size=len(data), sha256=hashlib.sha256(data).hexdigest())
            for name, data in sorted(self._members.items())
        }
        manifest = Manifest(
            format=BUNDLE_FORMAT,
            version=BUNDLE_VERSION,
            created_utc="",  # left empty: the same runs must give the same bytes
            prsa_version=prsa_version,
            full=full,
            experiments=sorted(experiments),
            runs=sorted(runs),
            members=members,
        )
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.parent / f".{out.name}.{os.getpid()}.tmp"
        try:
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
                entries = [("manifest.json", manifest.model_dump_json(indent=1).encode() + b"\n")]
                entries += sorted(self._members.items())
                for name, data in entries:
                    info = zipfile.ZipInfo(name, date_time=_FIXED_DATE)
                    info.compress_type = zipfile.ZIP_STORED if name.endswith(".png") else zipfile.ZIP_DEFLATED
                    info.external_attr = (stat.S_IFREG | 0o644) << 16
                    zf.writestr(info, data)
            with tmp.open("rb") as f:
                os.fsync(f.fileno())
            tmp.replace(out)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        return out.stat().st_size
