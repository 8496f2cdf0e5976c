"""Shared parsing of strategy configs (observations, rewards) into readable errors.

A strategy config can be given as its name (``"prsa"``), as a mapping (from a spec
file) or as the pydantic model itself. Every failure becomes an
:class:`~prsa_cli.errors.InputError` that names the field and the allowed range, so
bad input stops before any episode starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, TypeAdapter, ValidationError

from prsa_cli.errors import InputError, input_error

M = TypeVar("M", bound=BaseModel)


def validation_error_to_input_error(
    exc: ValidationError,
    section: str,
    source: str | Path | None,
    kind: str | None = None,
    model: type[BaseModel] | None = None,
) -> InputError:
    """One paragraph naming each bad field (``section.field``), what is wrong and the fix."""
    problems = []
    fields = []
    extra = False
    for err in exc.errors():
        parts = [str(part) for part in err["loc"]]
        if parts and kind is not None and parts[0] == kind:
            parts = parts[1:]  # a discriminated union puts the kind first in the location
        field = ".".join([section, *parts])
        fields.append(field)
        extra = extra or err["type"] == "extra_forbidden"
        got = "" if err["type"] == "missing" else f" (got {err['input']!r})"
        problems.append(f"{err['msg'].removeprefix('Value error, ')}{got}")
    fix = "use a value in the allowed range (the ranges are listed in docs/env.md)"
    if extra and model is not None:
        fix = f"remove the unknown field; {kind or section} accepts {', '.join(model.model_fields)}"
    if len(fields) == 1:
        return input_error(source, fields[0], problems[0], fix)
    text = "; ".join(f"'{f}': {p}" for f, p in zip(fields, problems, strict=True))
    return input_error(source, section, text, fix)


def parse_config(
    value: str | Mapping[str, Any] | BaseModel,
    adapter: TypeAdapter[M],
    defaults: Mapping[str, type[BaseModel]],
    section: str,
    source: str | Path | None = None,
) -> M:
    """Resolve a strategy name, mapping or model into a validated config of ``adapter``'s type."""
    if isinstance(value, tuple(defaults.values())):
        return value  # type: ignore[return-value]  # validated when it was built
    if isinstance(value, BaseModel):
        raise input_error(
            source,
            section,
            f"{type(value).__name__} is not a {section} config",
            f"give one of {', '.join(sorted(defaults))}",
        )
    if isinstance(value, str):
        if value not in defaults:
            raise input_error(
                source,
                section,
                f"unknown {section} '{value}'",
                f"choose one of {', '.join(sorted(defaults))}",
            )
        return adapter.validate_python({"kind": value})
    if isinstance(value, Mapping):
        kind = value.get("kind")
        if kind not in defaults:
            raise input_error(
                source,
                f"{section}.kind",
                f"unknown {section} kind {kind!r}",
                f"set 'kind' to one of {', '.join(sorted(defaults))}",
            )
        try:
            return adapter.validate_python(dict(value))
        except ValidationError as exc:
            raise validation_error_to_input_error(
                exc, section, source, str(kind), defaults[str(kind)]
            ) from None
    raise input_error(
        source,
        section,
        f"expected a name or a mapping, got {type(value).__name__}",
        f"give one of {', '.join(sorted(defaults))} or a mapping with a 'kind'",
    )
