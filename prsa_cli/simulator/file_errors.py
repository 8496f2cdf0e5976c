"""Readable errors for pydantic validation failures of the simulator's input files
(world TOML files and ROS map YAML files): one paragraph naming the file, the field,
the problem and the fix."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from prsa_cli.errors import InputError, input_error


def _loc_path(loc: tuple[int | str, ...], tags: set[str]) -> tuple[str, str]:
    """('obstacles', 2, 'box', 'center', 0) -> ('obstacles[2].center[0]', 'box')."""
    out = ""
    tag = ""
    prev_int = False
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
            prev_int = True
            continue
        if prev_int and part in tags:
            tag = part
            prev_int = False
            continue
        out += f".{part}" if out else part
        prev_int = False
    return out, tag


def pydantic_error(
    source: str | Path,
    exc: ValidationError,
    *,
    allowed: dict[str, tuple[str, ...]],
    doc: str,
    obstacle_types: tuple[str, ...] = (),
    dynamic_types: tuple[str, ...] = (),
) -> InputError:
    """One readable :class:`InputError` for a pydantic ``ValidationError`` on file ``source``.

    ``allowed`` maps a field group ("" for the top level, "box", "dynamic circle", "tasks")
    to its field names, for the "unknown field" message; ``doc`` is the default fix.
    """
    # a typo (unknown field or type) usually also causes a "missing" error: report it first
    priority = {"extra_forbidden": 0, "union_tag_invalid": 0, "union_tag_not_found": 0, "finite_number": 1}
    errors = sorted(exc.errors(include_url=False), key=lambda e: priority.get(e["type"], 2))
    err = errors[0]
    field, tag = _loc_path(tuple(err["loc"]), {"segment", "box", "polygon", "circle"})
    kind = err["type"]
    value = err.get("input")
    fix = doc
    if kind == "union_tag_invalid":
        field = f"{field}.type" if field else "type"
        kinds = dynamic_types if field.startswith("dynamic") else obstacle_types
        tag_value = err.get("ctx", {}).get("tag", value)
        problem = f"unknown obstacle type '{tag_value}'"
        fix = f"use one of: {', '.join(kinds)}"
    elif kind == "union_tag_not_found":
        field = f"{field}.type" if field else "type"
        kinds = dynamic_types if field.startswith("dynamic") else obstacle_types
        problem = "the obstacle has no 'type'"
        fix = f"add type = one of: {', '.join(kinds)}"
    elif kind == "finite_number":
        problem = f"must be a finite number, got {value!r}"
        fix = "replace NaN/inf with a finite value (coordinates are in metres)"
    elif kind == "extra_forbidden":
        name = field.rsplit(".", 1)[-1]
        group = tag or ""
        if field.startswith("dynamic") and tag:
            group = f"dynamic {tag}"
        elif field.startswith("tasks"):
            group = "tasks"
        known = allowed.get(group, allowed.get("", ()))
        problem = f"unknown field '{name}'"
        fix = f"remove it or fix its spelling; allowed here: {', '.join(known)}"
    elif kind == "missing":
        problem = "this required field is missing"
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        problem = f"{err['msg'].lower()}, got {value!r}"
    elif kind == "value_error":
        problem = str(err.get("ctx", {}).get("error", err["msg"]))
    else:
        problem = f"{err['msg']}" + (
            f", got {value!r}" if value is not None and not isinstance(value, dict) else ""
        )
    more = len(errors) - 1
    if more:
        problem += f" (and {more} more problem{'s' if more > 1 else ''})"
    return input_error(source, field or None, problem, fix)
