"""How a resolved spec becomes MLflow params and a run identity: canonical JSON, its sha256
(the spec hash that finds and skips trained runs), flattened ``a.b`` params and TOML text."""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def sha256_json(obj: Any) -> str:
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()


def spec_hash(model: BaseModel) -> str:
    """sha256 of the canonical JSON (sorted keys, no spaces) of the resolved model, with each
    world file named by its content rather than its path (see :func:`location_free`)."""
    return sha256_json(location_free(model.model_dump(mode="json")))


def location_free(obj: Any) -> Any:
    """``obj`` with every world file reference ``{"kind": "file", "path": P}`` carrying the sha256
    of the file (and of the map image a ROS YAML names) instead of its absolute path: the same
    spec in another checkout, or on another machine, has the same hash."""
    if isinstance(obj, Mapping):
        if obj.get("kind") == "file" and isinstance(obj.get("path"), str):
            return {**obj, "path": file_identity(str(obj["path"]))}
        return {k: location_free(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [location_free(v) for v in obj]
    return obj


def file_identity(path: str) -> str:
    """``sha256:<hex>`` of a world file and, for a ROS map YAML, the image it names."""
    import re
    from pathlib import Path

    file = Path(path)
    try:
        stat = file.stat()
        image = None
        if file.suffix.lower() in (".yaml", ".yml"):
            text = file.read_text(encoding="utf-8", errors="replace")
            match = re.search(r"^image:\s*(\S+)", text, re.M)
            image = file.parent / match.group(1).strip("'\"") if match else None
        image_stat = image.stat() if image is not None and image.is_file() else None
    except OSError:
        return path  # not on this machine: the path is all there is
    return _file_identity(
        str(file), stat.st_mtime_ns, stat.st_size, None if image_stat is None else str(image),
        None if image_stat is None else (image_stat.st_mtime_ns, image_stat.st_size),
    )  # fmt: skip


@functools.lru_cache(maxsize=256)
def _file_identity(
    path: str, _mtime_ns: int, _size: int, image: str | None, _image_stat: tuple[int, int] | None
) -> str:
    from pathlib import Path

    digest = hashlib.sha256(Path(path).read_bytes())
    if image is not None:
        digest.update(Path(image).read_bytes())
    return "sha256:" + digest.hexdigest()


def flatten(obj: Any, prefix: str = "") -> dict[str, str]:
    """``{"a": {"b": 1}}`` → ``{"a.b": "1"}``; arrays become JSON text (MLflow params are strings)."""
    out: dict[str, str] = {}
    if isinstance(obj, Mapping):
        for key, value in obj.items():
            out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(obj, list | tuple):
        out[prefix] = json.dumps(obj)
    else:
        out[prefix] = "null" if obj is None else str(obj)
    return out


def to_toml(model: BaseModel) -> str:
    """The model as TOML (``None`` fields are left out: TOML has no null)."""
    import tomli_w

    return tomli_w.dumps(model.model_dump(mode="json", exclude_none=True))
