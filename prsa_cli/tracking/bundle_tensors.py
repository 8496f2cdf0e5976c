"""The two safetensors members of a bundle: torch checkpoints and packed trajectories.

Torch checkpoints (zipped pickles) travel as safetensors: :func:`encode_tree` splits a
checkpoint's nested dict into flat named tensors and a JSON skeleton that points at
them, and :func:`decode_tree` rebuilds the dict; importing writes a ``.pt`` file again
with :func:`prsa_cli.agents.checkpoint.write_file`, from data that was never unpickled.

A ``trajectories/<env>.json`` artifact travels packed (:func:`pack_trajectories`): the
xy paths as delta-coded integer millimetres (6x smaller), unpacked on import to the very
same bytes (checked on export).

Reading either refuses (exit 2, :func:`~.bundle_json.bundle_error`) a file whose header
is not a JSON object of tensor entries, a dtype outside :data:`KNOWN_DTYPES` (what numpy
and torch both hold: no BF16 or F8), a skeleton that is not the shape :func:`encode_tree`
writes, and packed arrays of the wrong kind or that do not add up.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from prsa_cli.tracking.bundle_json import bundle_error, load_json

TREE_METADATA_KEY = "prsa_tree"
KNOWN_DTYPES = ("BOOL", "U8", "I8", "U16", "I16", "U32", "I32", "U64", "I64", "F16", "F32", "F64")
MAX_HEADER_BYTES = 100 << 20  # [bytes] a safetensors JSON header
_MARKERS = ("__tensor__", "__tuple__", "__items__")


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


def check_tree(skeleton: Any, arrays: Mapping[str, Any], where: str) -> None:
    """Refuse a skeleton that :func:`encode_tree` could not have written (depth is bounded by
    :func:`~.bundle_json.load_json`, so the recursion is too)."""

    def walk(obj: Any, at: str) -> None:
        if obj is None or isinstance(obj, bool | int | float | str):
            return
        if isinstance(obj, list):
            for i, v in enumerate(obj):
                walk(v, f"{at}[{i}]")
            return
        if not isinstance(obj, dict):  # unreachable from JSON; kept for a clear message
            raise bundle_error(where, f"the skeleton holds a {type(obj).__name__} at {at}")
        marker = next((m for m in _MARKERS if m in obj), None)
        if marker is None:
            if any(k.startswith("__") for k in obj):
                raise bundle_error(where, f"the skeleton has a key starting with '__' at {at}")
            for k, v in obj.items():
                walk(v, f"{at}.{k}")
        elif marker == "__tensor__":
            name = obj["__tensor__"]
            if not set(obj) <= {"__tensor__", "numpy"} or not isinstance(obj.get("numpy", False), bool):
                raise bundle_error(where, f"malformed tensor reference in the skeleton at {at}")
            if not isinstance(name, str) or name not in arrays:
                raise bundle_error(
                    where, f"the skeleton names a tensor '{str(name)[:64]}' that the file does not hold"
                )
        elif set(obj) != {marker} or not isinstance(obj[marker], list):
            raise bundle_error(where, f"malformed {marker} entry in the skeleton at {at}")
        elif marker == "__tuple__":
            walk(obj["__tuple__"], at)
        else:
            for i, item in enumerate(obj["__items__"]):
                if not (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str | int)):
                    raise bundle_error(where, f"malformed __items__ entry in the skeleton at {at}[{i}]")
                walk(item[1], f"{at}[{i}]")

    walk(skeleton, "the root")


def decode_tree(skeleton: Any, arrays: Mapping[str, np.ndarray[Any, Any]], where: str) -> Any:
    """The inverse of :func:`encode_tree` (tensors come back as torch tensors); the skeleton is
    checked first (:func:`check_tree`)."""
    import torch

    check_tree(skeleton, arrays, where)

    def walk(obj: Any) -> Any:
        if isinstance(obj, list):
            return [walk(v) for v in obj]
        if isinstance(obj, dict):
            if "__tensor__" in obj:
                array = arrays[obj["__tensor__"]]
                return array.copy() if obj.get("numpy") else torch.from_numpy(array.copy())
            if "__tuple__" in obj:
                return tuple(walk(v) for v in obj["__tuple__"])
            if "__items__" in obj:
                return {k: walk(v) for k, v in obj["__items__"]}
            return {k: walk(v) for k, v in obj.items()}
        return obj

    return walk(skeleton)


def tensor_file_bytes(tree: Any) -> bytes:
    """A checkpoint payload as one safetensors file (skeleton in its metadata)."""
    from safetensors.numpy import save

    skeleton, arrays = encode_tree(tree)
    return save(arrays, metadata={TREE_METADATA_KEY: json.dumps(skeleton)})


def read_tensor_bytes(data: bytes, where: str) -> Any:
    """The payload of a safetensors member written by :func:`tensor_file_bytes`."""
    skeleton, arrays = _load(data, where)
    return decode_tree(skeleton, arrays, where)


def read_tensor_file(path: Path, where: str) -> Any:
    """:func:`read_tensor_bytes` of the file at ``path``."""
    return read_tensor_bytes(path.read_bytes(), where)


def _load(data: bytes, where: str) -> tuple[Any, dict[str, np.ndarray[Any, Any]]]:
    """The skeleton and the arrays of a safetensors member, every header entry checked."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    metadata = safetensors_metadata(data, where)
    if TREE_METADATA_KEY not in metadata:
        raise bundle_error(where, f"the safetensors metadata has no '{TREE_METADATA_KEY}' skeleton")
    skeleton = load_json(metadata[TREE_METADATA_KEY], where, f"the {TREE_METADATA_KEY} skeleton")
    try:
        arrays = load(data)
    except (SafetensorError, ValueError) as exc:
        raise bundle_error(where, f"not a valid safetensors file ({str(exc)[:200]})") from None
    return skeleton, arrays


def safetensors_metadata(data: bytes, where: str) -> dict[str, str]:
    """The ``__metadata__`` map of a safetensors file, read from its JSON header, whose
    every tensor entry is checked: a known dtype, a shape of sizes, two data offsets."""
    if len(data) < 8:
        raise bundle_error(where, "too short for a safetensors file")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8 or n > MAX_HEADER_BYTES:
        raise bundle_error(where, "the safetensors header length is larger than the file")
    header = load_json(data[8 : 8 + n], where, "the safetensors header")
    if not isinstance(header, dict):
        raise bundle_error(where, "the safetensors header is not JSON")
    meta = header.get("__metadata__")
    if not isinstance(meta, dict) or not all(isinstance(v, str) for v in meta.values()):
        raise bundle_error(where, "the safetensors file has no string metadata")
    for name, entry in header.items():
        if name != "__metadata__":
            _check_entry(name, entry, where)
    return meta


def _check_entry(name: str, entry: Any, where: str) -> None:
    shown = name[:64]
    if not isinstance(entry, dict) or set(entry) != {"dtype", "shape", "data_offsets"}:
        raise bundle_error(where, f"tensor '{shown}' has a malformed header entry")
    dtype, shape, offsets = entry["dtype"], entry["shape"], entry["data_offsets"]
    if dtype not in KNOWN_DTYPES:
        raise bundle_error(
            where,
            f"tensor '{shown}' has dtype {str(dtype)[:16]!r}, which prsa cannot load; "
            f"known: {', '.join(KNOWN_DTYPES)}",
            "export the checkpoint again with prsa export (it writes only these dtypes)",
        )
    if not (
        isinstance(shape, list)
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)
    ):
        raise bundle_error(where, f"tensor '{shown}' has a malformed shape")
    if not (
        isinstance(offsets, list)
        and len(offsets) == 2
        and all(isinstance(o, int) and o >= 0 for o in offsets)
    ):
        raise bundle_error(where, f"tensor '{shown}' has malformed data offsets")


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


_PACKED_ARRAYS = {"xy_delta_mm": 2, "lengths": 1, "negative_zero": 1}  # name -> ndim


def unpack_trajectories(data: bytes, where: str) -> bytes:
    """The inverse of :func:`pack_trajectories`: the original JSON bytes."""
    doc, arrays = _load(data, where)
    episodes = doc.get("episodes") if isinstance(doc, dict) else None
    if not isinstance(episodes, list) or not all(isinstance(ep, dict) for ep in episodes):
        raise bundle_error(where, "a packed trajectories file has no list of episode objects")
    for name, ndim in _PACKED_ARRAYS.items():
        array = arrays.get(name)
        if array is None or array.ndim != ndim or array.dtype.kind not in "iu":
            raise bundle_error(where, f"a packed trajectories file has no {ndim}-D integer array '{name}'")
    deltas, lengths, negative_zero = (arrays[name] for name in _PACKED_ARRAYS)
    if deltas.shape[1:] != (2,):
        raise bundle_error(where, "a packed trajectories file's xy_delta_mm is not N x 2")
    xy = np.cumsum(deltas.astype(np.int64), axis=0) / 1000.0
    flat = xy.reshape(-1)
    if len(negative_zero) and (negative_zero.min() < 0 or negative_zero.max() >= len(flat)):
        raise bundle_error(where, "a packed trajectories file's negative_zero points outside the path")
    flat[negative_zero] = -0.0
    if (
        len(lengths) != len(episodes)
        or (lengths < 0).any()
        or lengths.max(initial=0) > len(xy)
        or int(lengths.sum()) != len(xy)
    ):
        raise bundle_error(
            where, "a packed trajectories file does not add up (episode lengths and points differ)"
        )
    start = 0
    for ep, n in zip(episodes, lengths.tolist(), strict=True):
        ep["xy"] = xy[start : start + n].tolist()
        start += n
    return json.dumps(doc).encode()
