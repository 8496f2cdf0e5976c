"""The run bundle file: a zip that carries tracked runs from one store to another.

A bundle never holds code or pickles, so importing one cannot run anything: every
member is JSON, UTF-8 text, a PNG image or a safetensors file, and it is refused
whole, before anything is written, if any member breaks a rule below. Layout::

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

Torch checkpoints (zipped pickles) travel as safetensors: :func:`encode_tree` splits a
checkpoint's nested dict into flat named tensors and a JSON skeleton that points at
them, and :func:`decode_tree` rebuilds the dict; importing writes a ``.pt`` file again
with :func:`prsa_cli.agents.checkpoint.write_file`, from data that was never unpickled.

Rules checked by :func:`read_bundle` (each failure is an :class:`~prsa_cli.errors.InputError`,
exit 2): a readable, untruncated zip (CRC of every member); ``manifest.json`` of format
``prsa-bundle`` and version :data:`BUNDLE_VERSION`; member names that are relative,
without ``..``, backslashes or odd characters (no zip-slip); no symlinks, no encrypted
or oddly compressed members; no member over :data:`MAX_MEMBER_BYTES` and no more than
:data:`MAX_TOTAL_BYTES` in all (sizes from the zip directory, and reads capped at them);
only the allowed suffixes, each member's content matching its kind; the member list and
checksums equal to the manifest's; every run's ``run.json`` valid.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import struct
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from prsa_cli.errors import InputError

BUNDLE_FORMAT = "prsa-bundle"
BUNDLE_VERSION = 1
MAX_MEMBER_BYTES = 1 << 30  # [bytes] one member (a --full replay buffer is the largest)
MAX_TOTAL_BYTES = 4 << 30  # [bytes] a whole bundle, uncompressed
MAX_MEMBERS = 100_000
TENSOR_SUFFIX = ".st"  # a safetensors member
TEXT_SUFFIXES = (".json", ".csv", ".md", ".toml", ".txt", ".tex")
ALLOWED_SUFFIXES = (*TEXT_SUFFIXES, ".png", TENSOR_SUFFIX)
RUN_ID_RE = re.compile(r"^[0-9a-f]{32}$")
_MEMBER_RE = re.compile(r"^[A-Za-z0-9_.@=+\-]+(/[A-Za-z0-9_.@=+\-]+)*$")
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)  # zip timestamps: the same runs give the same bytes
TREE_METADATA_KEY = "prsa_tree"
Status = Literal["FINISHED", "KILLED", "FAILED"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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
    experiment: str = Field(min_length=1, max_length=500)
    status: Status
    start_time: int | None = Field(default=None, ge=0)  # [ms since the epoch]
    end_time: int | None = Field(default=None, ge=0)  # [ms since the epoch]
    tags: dict[str, str]
    params: dict[str, str]
    artifacts: list[str]  # artifact paths carried as files
    tensor_artifacts: list[str]  # artifact paths (torch checkpoints) carried as safetensors
    local_checkpoints: list[str]  # resumable checkpoint file names (--full)
    packed_artifacts: list[str] = []  # trajectories JSON artifacts carried packed (pack_trajectories)


@dataclass(frozen=True)
class Bundle:
    """A bundle that passed every check; its members are extracted under ``root``."""

    path: Path
    sha256: str
    manifest: Manifest
    runs: dict[str, BundleRun]
    root: Path

    def member(self, name: str) -> Path:
        return self.root / name


def run_member(run_id: str, *parts: str) -> str:
    return "/".join(("runs", run_id, *parts))


# =========================================================================== tensor trees
def encode_tree(tree: Any) -> tuple[Any, dict[str, np.ndarray[Any, Any]]]:
    """Split a checkpoint payload into a JSON-able skeleton and flat named arrays.

    Tensors and arrays become ``{"__tensor__": name}``; tuples ``{"__tuple__": [...]}``;
    dicts with non-string keys (optimizer states) ``{"__items__": [[key, value], ...]}``.
    """
    import torch

    arrays: dict[str, np.ndarray[Any, Any]] = {}

    def walk(obj: Any) -> Any:
        if isinstance(obj, torch.Tensor):
            name = f"t{len(arrays)}"
            arrays[name] = obj.detach().cpu().contiguous().numpy().copy()
            return {"__tensor__": name}
        if isinstance(obj, np.ndarray):
            if obj.dtype == object:
                raise TypeError("object arrays cannot be carried in a bundle")
            name = f"t{len(arrays)}"
            arrays[name] = np.ascontiguousarray(obj)
            return {"__tensor__": name, "numpy": True}
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, tuple):
            return {"__tuple__": [walk(v) for v in obj]}
        if isinstance(obj, list):
            return [walk(v) for v in obj]
        if isinstance(obj, dict):
            if all(isinstance(k, str) and not k.startswith("__") for k in obj):
                return {k: walk(v) for k, v in obj.items()}
            return {"__items__": [[k, walk(v)] for k, v in obj.items()]}
        if obj is None or isinstance(obj, bool | int | float | str):
            return obj
        raise TypeError(f"a {type(obj).__name__} cannot be carried in a bundle")

    return walk(tree), arrays


def decode_tree(skeleton: Any, arrays: Mapping[str, np.ndarray[Any, Any]], where: str) -> Any:
    """The inverse of :func:`encode_tree` (tensors come back as torch tensors)."""
    import torch

    def walk(obj: Any) -> Any:
        if isinstance(obj, list):
            return [walk(v) for v in obj]
        if isinstance(obj, dict):
            if "__tensor__" in obj:
                name = obj["__tensor__"]
                if not isinstance(name, str) or name not in arrays:
                    raise _bad(where, f"the skeleton names a tensor '{name}' that the file does not hold")
                array = arrays[name]
                return array.copy() if obj.get("numpy") else torch.from_numpy(array.copy())
            if "__tuple__" in obj:
                return tuple(walk(v) for v in obj["__tuple__"])
            if "__items__" in obj:
                items = obj["__items__"]
                if not isinstance(items, list) or not all(
                    isinstance(i, list) and len(i) == 2 and isinstance(i[0], str | int) for i in items
                ):
                    raise _bad(where, "malformed __items__ entry in the skeleton")
                return {k: walk(v) for k, v in items}
            return {k: walk(v) for k, v in obj.items()}
        return obj

    return walk(skeleton)


def tensor_file_bytes(tree: Any) -> bytes:
    """A checkpoint payload as one safetensors file (skeleton in its metadata)."""
    from safetensors.numpy import save

    skeleton, arrays = encode_tree(tree)
    return save(arrays, metadata={TREE_METADATA_KEY: json.dumps(skeleton)})


def read_tensor_file(path: Path, where: str) -> Any:
    """The payload of a safetensors member written by :func:`tensor_file_bytes`."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    data = path.read_bytes()
    try:
        metadata = _safetensors_metadata(data, where)
        arrays = load(data)
    except SafetensorError as exc:
        raise _bad(where, f"not a valid safetensors file ({exc})") from None
    try:
        skeleton = json.loads(metadata[TREE_METADATA_KEY])
    except (KeyError, json.JSONDecodeError):
        raise _bad(where, f"the safetensors metadata has no valid '{TREE_METADATA_KEY}' skeleton") from None
    return decode_tree(skeleton, arrays, where)


def _safetensors_metadata(data: bytes, where: str) -> dict[str, str]:
    """The ``__metadata__`` map of a safetensors file, read from its JSON header."""
    if len(data) < 8:
        raise _bad(where, "too short for a safetensors file")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8 or n > 100 * (1 << 20):
        raise _bad(where, "the safetensors header length is larger than the file")
    try:
        header = json.loads(data[8 : 8 + n])
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise _bad(where, "the safetensors header is not JSON") from None
    meta = header.get("__metadata__") if isinstance(header, dict) else None
    if not isinstance(meta, dict) or not all(isinstance(v, str) for v in meta.values()):
        raise _bad(where, "the safetensors file has no string metadata")
    return meta


# =========================================================================== trajectories
def pack_trajectories(text: bytes) -> bytes | None:
    """A ``trajectories/<env>.json`` artifact as a safetensors file, or ``None`` when packing
    would not give back the same bytes (then the file travels as it is).

    The xy paths are rounded to millimetres when logged, so they are exact integers in mm;
    they are stored as per-step differences (small numbers that compress well), and the
    rest of the document as a JSON skeleton.
    """
    from safetensors.numpy import save

    try:
        doc = json.loads(text)
        paths = [np.asarray(ep["xy"], dtype=np.float64).reshape(-1, 2) for ep in doc["episodes"]]
    except (ValueError, KeyError, TypeError):
        return None
    for ep in doc["episodes"]:
        ep["xy"] = None
    lengths = np.array([len(p) for p in paths], dtype=np.int64)
    metres = np.concatenate(paths) if paths else np.zeros((0, 2))
    joined = np.rint(metres * 1000.0).astype(np.int64)
    deltas = np.diff(joined, axis=0, prepend=np.zeros((1, 2), dtype=np.int64))
    deltas = deltas.astype(np.int16 if np.abs(deltas).max(initial=0) < 2**15 else np.int32)  # steps are mm
    negative_zero = np.flatnonzero((metres == 0.0) & np.signbit(metres)).astype(
        np.int64
    )  # "-0.0" in the JSON
    packed = save(
        {"xy_delta_mm": deltas, "lengths": lengths, "negative_zero": negative_zero},
        metadata={TREE_METADATA_KEY: json.dumps(doc)},
    )
    return packed if unpack_trajectories(packed, "<export>") == text else None


def unpack_trajectories(data: bytes, where: str) -> bytes:
    """The inverse of :func:`pack_trajectories`: the original JSON bytes."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    try:
        doc = json.loads(_safetensors_metadata(data, where)[TREE_METADATA_KEY])
        arrays = load(data)
        xy = np.cumsum(arrays["xy_delta_mm"].astype(np.int64), axis=0) / 1000.0
        flat = xy.reshape(-1)
        flat[arrays["negative_zero"]] = -0.0
        lengths = arrays["lengths"]
        episodes = doc["episodes"]
    except (SafetensorError, KeyError, json.JSONDecodeError, TypeError, IndexError, ValueError) as exc:
        raise _bad(where, f"a packed trajectories file is malformed ({type(exc).__name__})") from None
    if len(lengths) != len(episodes) or int(lengths.sum()) != len(xy) or (lengths < 0).any():
        raise _bad(where, "a packed trajectories file does not add up (episode lengths and points differ)")
    start = 0
    for ep, n in zip(episodes, lengths.tolist(), strict=True):
        ep["xy"] = xy[start : start + n].tolist()
        start += n
    return json.dumps(doc).encode()


# =========================================================================== writing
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


# =========================================================================== reading
def _bad(where: str, problem: str, fix: str | None = None) -> InputError:
    text = f"bundle {where}: {problem}"
    fix = fix or "export it again with prsa export, or check that the file was copied whole"
    return InputError(
        f"{text.rstrip('.')}. The bundle was refused whole and nothing was imported. Fix: {fix}."
    )


def check_member_name(name: str, where: str) -> None:
    if (
        len(name) > 512
        or not _MEMBER_RE.match(name)
        or any(part in (".", "..") for part in name.split("/"))
        or name.count("/") > 24
    ):
        raise _bad(
            where,
            f"member '{name[:200]}' has an unsafe path (absolute, '..', a backslash or an odd character): "
            "it could write outside the import folder",
            "do not import this file; bundles written by prsa export never hold such paths",
        )


def _check_entry(info: zipfile.ZipInfo, where: str) -> None:
    name = info.filename
    check_member_name(name, where)
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise _bad(
            where,
            f"member '{name}' is a symbolic link",
            "do not import this file; bundles hold plain files only",
        )
    if stat.S_IFMT(mode) not in (0, stat.S_IFREG):  # 0: a zip tool that records no file type
        raise _bad(where, f"member '{name}' is not a plain file")
    if info.flag_bits & 0x1:
        raise _bad(where, f"member '{name}' is encrypted")
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise _bad(where, f"member '{name}' uses an unsupported compression method {info.compress_type}")
    if info.file_size > MAX_MEMBER_BYTES:
        raise _bad(
            where,
            f"member '{name}' is {info.file_size:,} bytes, over the limit of {MAX_MEMBER_BYTES:,}",
            "do not import this file (it may be a decompression bomb)",
        )
    if not name.endswith(ALLOWED_SUFFIXES):
        hint = (
            " (a pickle: bundles never hold pickles, since loading one can run code)"
            if name.endswith((".pt", ".pth", ".pkl", ".pickle", ".npy", ".npz", ".joblib"))
            else ""
        )
        raise _bad(
            where,
            f"member '{name}' has a suffix that bundles do not carry{hint}; "
            f"allowed: {', '.join(ALLOWED_SUFFIXES)}",
            "do not import this file",
        )


def _check_content(name: str, data: bytes, where: str) -> None:
    if name.endswith(".png"):
        if not data.startswith(_PNG_MAGIC):
            raise _bad(where, f"member '{name}' is not a PNG image")
    elif name.endswith(TENSOR_SUFFIX):
        _safetensors_metadata(data, f"{where}: {name}")
    else:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise _bad(where, f"member '{name}' is not UTF-8 text") from None
        if name.endswith(".json"):
            try:
                json.loads(text)
            except json.JSONDecodeError as exc:
                raise _bad(
                    where, f"member '{name}' is not valid JSON ({exc.msg}, line {exc.lineno})"
                ) from None


def read_bundle(path: Path, into: Path) -> Bundle:
    """Check every rule of the module docstring and extract the members under ``into``."""
    where = str(path)
    if not path.is_file():
        raise InputError(
            f"bundle {where}: no such file. Fix: give the path of a .zip written by prsa export."
        )
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise _bad(where, f"not a readable zip file ({exc}); it may be truncated or corrupt") from None
    with zf:
        infos = [i for i in zf.infolist() if not i.is_dir()]
        if len(infos) > MAX_MEMBERS:
            raise _bad(where, f"{len(infos):,} members, over the limit of {MAX_MEMBERS:,}")
        names = [i.filename for i in infos]
        if len(set(names)) != len(names):
            raise _bad(where, "two members have the same name")
        for info in infos:
            _check_entry(info, where)
        total = sum(i.file_size for i in infos)
        if total > MAX_TOTAL_BYTES:
            raise _bad(where, f"{total:,} bytes uncompressed, over the limit of {MAX_TOTAL_BYTES:,}")
        if "manifest.json" not in names:
            raise _bad(
                where, "no manifest.json: this is not a prsa bundle", "give a .zip written by prsa export"
            )
        manifest = _read_manifest(_read_member(zf, zf.getinfo("manifest.json"), where), where)
        listed = set(manifest.members)
        present = set(names) - {"manifest.json"}
        if listed != present:
            extra, missing = sorted(present - listed), sorted(listed - present)
            raise _bad(
                where, f"members differ from the manifest (not listed: {extra[:3]}, missing: {missing[:3]})"
            )
        for info in infos:
            if info.filename == "manifest.json":
                continue
            data = _read_member(zf, info, where)
            expected = manifest.members[info.filename]
            if len(data) != expected.size or hashlib.sha256(data).hexdigest() != expected.sha256:
                raise _bad(where, f"member '{info.filename}' does not match its checksum in the manifest")
            _check_content(info.filename, data, where)
            target = into / info.filename
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
    runs = {run_id: _read_run(into, run_id, manifest, where) for run_id in manifest.runs}
    _check_links(runs, where)
    return Bundle(path=path, sha256=digest.hexdigest(), manifest=manifest, runs=runs, root=into)


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> bytes:
    try:
        with zf.open(info) as member:
            data = member.read(info.file_size + 1)  # never more than the directory says
    except (zipfile.BadZipFile, EOFError, OSError, zlib.error) as exc:
        raise _bad(
            where, f"member '{info.filename}' cannot be read ({exc}); the file is truncated or corrupt"
        ) from None
    if len(data) != info.file_size:
        raise _bad(where, f"member '{info.filename}' is not the size the zip directory says")
    return data


def _read_manifest(data: bytes, where: str) -> Manifest:
    try:
        doc = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise _bad(where, "manifest.json is not valid JSON") from None
    if not isinstance(doc, dict) or doc.get("format") != BUNDLE_FORMAT:
        raise _bad(where, "manifest.json does not say format 'prsa-bundle': this is not a prsa bundle")
    version = doc.get("version")
    if version != BUNDLE_VERSION:
        raise _bad(
            where,
            f"bundle format version {version!r}; this prsa reads version {BUNDLE_VERSION}",
            "import it with the prsa version that wrote it (see the manifest's prsa_version), "
            "or export it again with this one",
        )
    try:
        manifest = Manifest.model_validate(doc)
    except ValidationError as exc:
        raise _bad(where, f"manifest.json is malformed: {_first_error(exc)}") from None
    for run_id in manifest.runs:
        if not RUN_ID_RE.match(run_id):
            raise _bad(where, f"manifest.json lists a malformed run id '{run_id[:64]}'")
    return manifest


def _read_run(root: Path, run_id: str, manifest: Manifest, where: str) -> BundleRun:
    name = run_member(run_id, "run.json")
    if name not in manifest.members:
        raise _bad(where, f"run {run_id} has no {name}")
    try:
        run = BundleRun.model_validate_json((root / name).read_bytes())
    except ValidationError as exc:
        raise _bad(where, f"{name} is malformed: {_first_error(exc)}") from None
    if run.run_id != run_id:
        raise _bad(where, f"{name} is for run {run.run_id}, not {run_id}")
    needed = [run_member(run_id, "metrics.json")]
    needed += [run_member(run_id, "artifacts", a) for a in run.artifacts]
    needed += [run_member(run_id, "tensors", a + TENSOR_SUFFIX) for a in run.tensor_artifacts]
    needed += [run_member(run_id, "local", c + TENSOR_SUFFIX) for c in run.local_checkpoints]
    needed += [run_member(run_id, "packed", a + TENSOR_SUFFIX) for a in run.packed_artifacts]
    for member in needed:
        check_member_name(member, where)
        if member not in manifest.members:
            raise _bad(where, f"run {run_id} names member '{member}', which the bundle does not hold")
    _read_metrics(root / run_member(run_id, "metrics.json"), f"{where}: run {run_id}")
    return run


def read_metrics(root: Path, run_id: str, where: str) -> dict[str, list[tuple[int, int, float]]]:
    return _read_metrics(root / run_member(run_id, "metrics.json"), f"{where}: run {run_id}")


def _read_metrics(path: Path, where: str) -> dict[str, list[tuple[int, int, float]]]:
    doc = json.loads(path.read_bytes())
    out: dict[str, list[tuple[int, int, float]]] = {}
    if not isinstance(doc, dict):
        raise _bad(where, "metrics.json is not an object")
    for key, series in doc.items():
        ok = isinstance(series, dict) and set(series) == {"step", "timestamp", "value"}
        columns = [series.get(c) for c in ("step", "timestamp", "value")] if ok else []
        if not ok or not all(isinstance(c, list) and len(c) == len(columns[0]) for c in columns):
            raise _bad(where, f"metric '{key}' is not three equal-length columns step, timestamp, value")
        try:
            out[key] = [(int(s), int(t), float(v)) for s, t, v in zip(*columns, strict=True)]
        except (TypeError, ValueError):
            raise _bad(where, f"metric '{key}' holds a non-number") from None
    return out


def _check_links(runs: Mapping[str, BundleRun], where: str) -> None:
    from prsa_cli.tracking import runs as tags

    for run in runs.values():
        for key in (tags.PARENT, tags.SOURCE_RUN):
            target = run.tags.get(key)
            if target is not None and target not in runs:
                raise _bad(
                    where, f"run {run.run_id} points ({key}) at run {target}, which the bundle does not hold"
                )


def metrics_doc(history: Mapping[str, Iterable[tuple[int, int, float]]]) -> dict[str, dict[str, list[Any]]]:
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


def _first_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    return f"field '{loc}': {err['msg']}"
