"""How a resolved spec becomes MLflow params and a run identity: canonical JSON, its sha256
(the spec hash that finds and skips trained runs), flattened ``a.b`` params and TOML text."""

from __future__ import annotations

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
    """sha256 of the canonical JSON (sorted keys, no spaces) of the resolved model."""
    return sha256_json(model.model_dump(mode="json"))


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
