"""A spec's problems: each located at the key path *in the file* where the value was
written, and reported together as one :class:`SpecError` (exit code 2)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from prsa_cli.errors import InputError


class SpecProblem:
    """One problem of a spec: where (file and key path), what, and the value given."""

    def __init__(self, file: str, key: str, message: str, value: Any = None, has_value: bool = False) -> None:
        self.file, self.key, self.message, self.value, self.has_value = file, key, message, value, has_value

    def __str__(self) -> str:
        given = f" (value given: {_short(self.value)})" if self.has_value else ""
        where = f"{self.key}: " if self.key else ""
        return f"{where}{self.message}{given}"

    def as_json(self) -> dict[str, Any]:
        return {"file": self.file, "key": self.key, "message": self.message, "value": _short(self.value)}


class SpecError(InputError):
    """An invalid spec: one readable report of every problem (exit code 2)."""

    def __init__(self, file: str, problems: Sequence[SpecProblem], context: str = "") -> None:
        self.file = file
        self.problems = list(problems)
        head = f"invalid spec {file}{f' ({context})' if context else ''}"
        if len(self.problems) == 1:
            text = f"{head}: {self.problems[0]}"
        else:
            text = head + f": {len(self.problems)} problems:\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(text)


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def key_path(path: Iterable[str | int]) -> str:
    """``("experiments", "t3", "configurations", 0)`` → ``experiments.t3.configurations[0]``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = part if re.fullmatch(r"[A-Za-z0-9_-]+", part) else json.dumps(part)
            out += f".{text}" if out else text
    return out


def problem_from_pydantic(file: str, err: Any, data: Any, origin_of: Any) -> SpecProblem:
    """Turn one pydantic error into a problem located in the file."""
    loc: list[str | int] = []
    node = data
    for part in err["loc"]:
        # a discriminated union inserts the tag (e.g. 'irsac') into loc: skip it
        if (
            isinstance(node, Mapping)
            and isinstance(part, str)
            and part not in node
            and node.get("kind") == part
        ):
            continue
        if loc and not isinstance(node, Mapping | list):
            break  # a shorthand string ("senv1", "denv0@0.2") was expanded: point at it
        loc.append(part)
        in_map = isinstance(node, Mapping) and part in node
        in_list = isinstance(node, list) and isinstance(part, int) and part < len(node)
        node = node[part] if in_map or in_list else None
    message = error_message(err)
    has_value = err["type"] != "missing" and "input" in err
    value = err.get("input")
    if err["type"] in ("union_tag_invalid", "union_tag_not_found") and isinstance(value, Mapping):
        value = value.get("kind")
        loc = [*loc, "kind"]
        has_value = err["type"] == "union_tag_invalid"
    nested = isinstance(value, Mapping) or (
        isinstance(value, list) and any(isinstance(v, Mapping) for v in value)
    )
    if nested and err["type"] != "extra_forbidden":
        has_value = False  # a whole table: the message says what is wrong with it
    return SpecProblem(file, origin_of(tuple(loc)), message, value, has_value)


def error_message(err: Any) -> str:
    """A pydantic error as one short sentence (friendlier for the common cases)."""
    kind = err["type"]
    ctx = err.get("ctx") or {}
    if kind == "union_tag_invalid":
        what = "strategy"
        loc = [p for p in err["loc"] if isinstance(p, str)]
        for section in ("observation", "reward", "algorithm", "world"):
            if section in loc:
                what = section
        expected = str(ctx.get("expected_tags", "")).replace("'", "")
        return f"unknown {what} '{ctx.get('tag')}'; choose one of {expected}"
    if kind == "union_tag_not_found":
        return "missing 'kind' (which strategy to use)"
    if kind == "extra_forbidden":
        return "unknown key (check the spelling; prsa schema lists every key)"
    if kind == "missing":
        return "required key is missing"
    msg = str(err["msg"])
    return msg.removeprefix("Value error, ")
