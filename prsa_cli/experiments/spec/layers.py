"""The layering of a spec file: deep-merged dict layers that remember, for each key, where
in the file (or which ``--set``) it came from; shorthands; ``--set`` parsing; the NaN scan."""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from prsa_cli.errors import InputError
from prsa_cli.experiments.spec.models import STRATEGY_KEYS, KeyPath
from prsa_cli.experiments.spec.problems import key_path


class Layers:
    """Deep-merges dict layers and remembers, for each key, where in the file it was written."""

    def __init__(self) -> None:
        self.data: dict[str, Any] = {}
        self.origins: dict[KeyPath, str] = {}

    def add(self, layer: Mapping[str, Any], origin: KeyPath | str, at: KeyPath = ()) -> None:
        target = self.data
        for part in at:
            target = target.setdefault(str(part), {})
        self._merge(target, layer, at, origin)

    def _merge(
        self, dst: dict[str, Any], src: Mapping[str, Any], path: KeyPath, origin: KeyPath | str
    ) -> None:
        for key, value in src.items():
            here = (*path, key)
            where: KeyPath | str = (*origin, key) if isinstance(origin, tuple) else origin
            old = dst.get(key)
            if isinstance(value, Mapping) and isinstance(old, dict):
                if "kind" in value and old.get("kind") != value["kind"]:
                    self._forget(here)
                    dst[key] = {}
                self._merge(dst[key], value, here, where)
            else:
                self._forget(here)
                dst[key] = copy.deepcopy(dict(value)) if isinstance(value, Mapping) else copy.deepcopy(value)
                self.origins[here] = key_path(where) if isinstance(where, tuple) else where

    def _forget(self, prefix: KeyPath) -> None:
        for k in [k for k in self.origins if k[: len(prefix)] == prefix]:
            del self.origins[k]

    def origin(self, path: KeyPath) -> str:
        """The file key path that set ``path`` (longest recorded prefix, plus the rest)."""
        for cut in range(len(path), 0, -1):
            found = self.origins.get(path[:cut])
            if found is not None:
                rest = key_path(path[cut:])
                if not rest:
                    return found
                return f"{found}{rest}" if rest.startswith("[") else f"{found}.{rest}"
        return key_path(path)


def normalize(entry: Mapping[str, Any]) -> dict[str, Any]:
    """Shorthands: ``observation = "prsa"`` → ``{kind = "prsa"}`` (also reward and algorithm)."""
    out = dict(entry)
    for key in STRATEGY_KEYS:
        if isinstance(out.get(key), str):
            out[key] = {"kind": out[key]}
    return out


def nonfinite(value: Any, path: KeyPath = ()) -> Iterable[tuple[KeyPath, float]]:
    if isinstance(value, float) and not math.isfinite(value):
        yield path, value
    elif isinstance(value, Mapping):
        for k, v in value.items():
            yield from nonfinite(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from nonfinite(v, (*path, i))


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"training.total_steps=1000"`` → ``(["training", "total_steps"], 1000)``; values are TOML."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise InputError(f"--set '{text}': expected KEY.PATH=VALUE, e.g. --set training.total_steps=1000")
    parts = key.split(".")
    if any(not re.fullmatch(r"[A-Za-z0-9_-]+", p) for p in parts):
        raise InputError(f"--set '{text}': '{key}' is not a dotted key path like training.total_steps")
    raw = raw.strip()
    try:
        value: Any = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word: a string (--set observation.kind=raw)
    return parts, value


def nest(parts: Sequence[str], value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        out = {part: out}
    return out
