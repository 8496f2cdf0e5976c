"""Reading a bundle: every rule checked, nothing written outside a scratch folder.

Rules of the zip and its members (each failure is an :class:`~prsa_cli.errors.InputError`,
exit 2, naming the bundle, the member and the fix):

- a readable, untruncated zip (CRC of every member), of at most
  :data:`~.bundle_format.MAX_MEMBERS` entries;
- member names that are relative, without ``..``, backslashes or odd characters (no
  zip-slip), of components a filesystem holds, and that do not collide
  (:func:`~.bundle_format.name_clash`);
- no symlinks, no encrypted, patched or oddly compressed members (zip flag bits other
  than those of :data:`_ALLOWED_FLAGS`);
- no member over :data:`~.bundle_format.MAX_MEMBER_BYTES` and no more than
  :data:`~.bundle_format.MAX_TOTAL_BYTES` in all (sizes from the zip directory, and reads
  capped at them);
- only the allowed suffixes, each member's content matching its kind (JSON within
  :func:`~.bundle_json.load_json`'s limits, UTF-8 text, PNG, a safetensors header of
  known dtypes);
- ``manifest.json`` of format ``prsa-bundle`` and version
  :data:`~.bundle_format.BUNDLE_VERSION`, its member list and checksums equal to the zip's;
- every run valid (:mod:`.bundle_checks`).
"""

from __future__ import annotations

import hashlib
import stat
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from prsa_cli.errors import InputError
from prsa_cli.tracking import bundle_format as bf
from prsa_cli.tracking.bundle_checks import check_experiment_name, first_error, read_runs
from prsa_cli.tracking.bundle_json import bundle_error, load_json
from prsa_cli.tracking.bundle_tensors import safetensors_metadata
from prsa_cli.tracking.store import TrackingError

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# general-purpose flag bits a member may carry: 1-2 deflate options, 3 sizes after the data,
# 11 UTF-8 names. Refused: 0 and 6 (encryption), 5 (patched data), 13 (masked headers), ...
_ALLOWED_FLAGS = 0x0002 | 0x0004 | 0x0008 | 0x0800
# what zipfile raises on a damaged or hostile archive (it has no single base class for them)
_ZIP_ERRORS = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    OSError,
    EOFError,
    ValueError,
    NotImplementedError,
    struct.error,
    zlib.error,
    OverflowError,
)


def read_bundle(path: Path, into: Path) -> bf.Bundle:
    """Check every rule of the module docstring and extract the members under ``into``."""
    where = str(path)
    if not path.is_file():
        raise InputError(
            f"bundle {where}: no such file. Fix: give the path of a .zip written by prsa export."
        )
    digest = _sha256(path)
    try:
        zf = zipfile.ZipFile(path)
    except _ZIP_ERRORS as exc:
        raise bundle_error(
            where, f"not a readable zip file ({_short(exc)}); it may be truncated or corrupt"
        ) from None
    with zf:
        infos = _entries(zf, where)
        manifest = _read_manifest(_read_member(zf, zf.getinfo("manifest.json"), where), where)
        listed = set(manifest.members)
        present = {i.filename for i in infos} - {"manifest.json"}
        if listed != present:
            extra, missing = sorted(present - listed), sorted(listed - present)
            raise bundle_error(
                where, f"members differ from the manifest (not listed: {extra[:3]}, missing: {missing[:3]})"
            )
        for info in infos:
            if info.filename != "manifest.json":
                _extract(zf, info, manifest.members[info.filename], into, where)
    runs, metrics = read_runs(into, manifest, where)
    return bf.Bundle(path=path, sha256=digest, manifest=manifest, runs=runs, metrics=metrics, root=into)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _short(exc: BaseException) -> str:
    return str(exc)[:200] or type(exc).__name__


def _entries(zf: zipfile.ZipFile, where: str) -> list[zipfile.ZipInfo]:
    """The zip's file entries, each checked, with the checks over all of them."""
    every = zf.infolist()
    if len(every) > bf.MAX_MEMBERS:
        raise bundle_error(where, f"{len(every):,} members, over the limit of {bf.MAX_MEMBERS:,}")
    infos = [i for i in every if not i.is_dir()]  # folders are never written
    for info in infos:
        _check_entry(info, where)
    clash = bf.name_clash(i.filename for i in infos)
    if clash:
        raise bundle_error(where, f"two members collide: {clash}")
    total = sum(i.file_size for i in infos)
    if total > bf.MAX_TOTAL_BYTES:
        raise bundle_error(where, f"{total:,} bytes uncompressed, over the limit of {bf.MAX_TOTAL_BYTES:,}")
    if "manifest.json" not in {i.filename for i in infos}:
        raise bundle_error(
            where, "no manifest.json: this is not a prsa bundle", "give a .zip written by prsa export"
        )
    return infos


def _check_entry(info: zipfile.ZipInfo, where: str) -> None:
    name = info.filename
    bf.check_member_name(name, where)
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise bundle_error(
            where,
            f"member '{name}' is a symbolic link",
            "do not import this file; bundles hold plain files only",
        )
    if stat.S_IFMT(mode) not in (0, stat.S_IFREG):  # 0: a zip tool that records no file type
        raise bundle_error(where, f"member '{name}' is not a plain file")
    if info.flag_bits & 0x1:
        raise bundle_error(where, f"member '{name}' is encrypted")
    if info.flag_bits & ~_ALLOWED_FLAGS:
        raise bundle_error(
            where,
            f"member '{name}' carries zip flags {info.flag_bits:#06x} (encryption or patched data) "
            "that bundles never use",
        )
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise bundle_error(
            where, f"member '{name}' uses an unsupported compression method {info.compress_type}"
        )
    if info.file_size > bf.MAX_MEMBER_BYTES:
        raise bundle_error(
            where,
            f"member '{name}' is {info.file_size:,} bytes, over the limit of {bf.MAX_MEMBER_BYTES:,}",
            "do not import this file (it may be a decompression bomb)",
        )
    if not name.endswith(bf.ALLOWED_SUFFIXES):
        hint = (
            " (a pickle: bundles never hold pickles, since loading one can run code)"
            if name.endswith((".pt", ".pth", ".pkl", ".pickle", ".npy", ".npz", ".joblib"))
            else ""
        )
        raise bundle_error(
            where,
            f"member '{name}' has a suffix that bundles do not carry{hint}; "
            f"allowed: {', '.join(bf.ALLOWED_SUFFIXES)}",
            "do not import this file",
        )


def _extract(
    zf: zipfile.ZipFile, info: zipfile.ZipInfo, expected: bf.MemberInfo, into: Path, where: str
) -> None:
    data = _read_member(zf, info, where)
    if len(data) != expected.size or hashlib.sha256(data).hexdigest() != expected.sha256:
        raise bundle_error(where, f"member '{info.filename}' does not match its checksum in the manifest")
    _check_content(info.filename, data, where)
    target = into / info.filename
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    except OSError as exc:  # the scratch folder, not the bundle: a full disk, say
        raise TrackingError(
            f"bundle {where}: member '{info.filename}' cannot be unpacked into the scratch folder "
            f"{into} ({_short(exc)}); nothing was imported. Fix: free space there, or point TMPDIR elsewhere."
        ) from None


def _check_content(name: str, data: bytes, where: str) -> None:
    if name.endswith(".png"):
        if not data.startswith(_PNG_MAGIC):
            raise bundle_error(where, f"member '{name}' is not a PNG image")
    elif name.endswith(bf.TENSOR_SUFFIX):
        safetensors_metadata(data, f"{where}: {name}")
    else:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise bundle_error(where, f"member '{name}' is not UTF-8 text") from None
        if name.endswith(".json"):
            load_json(text, where, f"member '{name}'")


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> bytes:
    try:
        with zf.open(info) as member:
            data = member.read(info.file_size + 1)  # never more than the directory says
    except _ZIP_ERRORS as exc:
        raise bundle_error(
            where,
            f"member '{info.filename}' cannot be read ({_short(exc)}); the file is truncated or corrupt",
        ) from None
    if len(data) != info.file_size:
        raise bundle_error(where, f"member '{info.filename}' is not the size the zip directory says")
    return data


def _read_manifest(data: bytes, where: str) -> bf.Manifest:
    doc: Any = load_json(data, where, "manifest.json")
    if not isinstance(doc, dict) or doc.get("format") != bf.BUNDLE_FORMAT:
        raise bundle_error(
            where, "manifest.json does not say format 'prsa-bundle': this is not a prsa bundle"
        )
    version = doc.get("version")
    if version != bf.BUNDLE_VERSION or isinstance(version, bool):
        raise bundle_error(
            where,
            f"bundle format version {repr(version)[:20]}; this prsa reads version {bf.BUNDLE_VERSION}",
            "import it with the prsa version that wrote it (see the manifest's prsa_version), "
            "or export it again with this one",
        )
    try:
        manifest = bf.Manifest.model_validate(doc)
    except ValidationError as exc:
        raise bundle_error(where, f"manifest.json is malformed: {first_error(exc)}") from None
    if len(manifest.runs) > bf.MAX_RUNS:
        raise bundle_error(
            where, f"manifest.json lists {len(manifest.runs):,} runs, over the limit of {bf.MAX_RUNS:,}"
        )
    if len(set(manifest.runs)) != len(manifest.runs):
        raise bundle_error(where, "manifest.json lists a run twice")
    for run_id in manifest.runs:
        if not bf.RUN_ID_RE.match(run_id):
            raise bundle_error(where, f"manifest.json lists a malformed run id '{run_id[:64]}'")
    for i, name in enumerate(manifest.experiments):
        check_experiment_name(name, where, f"manifest.json experiments[{i}]")
    return manifest
