"""The two primitives every bundle check shares: the refusal message, and a bounded JSON reader.

A refusal is an :class:`~prsa_cli.errors.InputError` (exit 2) of one paragraph: the bundle
file, the member or field, the problem, and the fix. :func:`load_json` parses a member
the way every reader of a bundle must: Python's ``json`` raises ``RecursionError`` on deep
nesting and ``ValueError`` on integers of over 4,300 digits, and the recursive checks after
it would overflow the stack on a document the parser still accepted, so depth and integer
size are bounded here, with limits far above what ``prsa export`` writes (depth 8 and
41-bit integers in the committed bundles).
"""

from __future__ import annotations

import json
from typing import Any

from prsa_cli.errors import InputError

MAX_JSON_DEPTH = 64  # [levels] of nested arrays and objects in one JSON document
MAX_INT_DIGITS = 40  # [decimal digits] a PCG64 state (a 128-bit int) has 39
_DEFAULT_FIX = "export it again with prsa export, or check that the file was copied whole"


def bundle_error(where: str, problem: str, fix: str | None = None) -> InputError:
    """The refusal of a bundle: ``bundle WHERE: PROBLEM. ... Fix: FIX.`` (exit 2)."""
    text = f"bundle {where}: {problem}"
    return InputError(
        f"{text.rstrip('.')}. The bundle was refused whole and nothing was imported. "
        f"Fix: {(fix or _DEFAULT_FIX).rstrip('.')}."
    )


class _HugeIntError(Exception):
    def __init__(self, digits: int) -> None:
        self.digits = digits


def _bounded_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _HugeIntError(digits)
    return int(text)


def load_json(data: bytes | str, where: str, what: str) -> Any:
    """Parse ``what`` (``member 'runs/<id>/run.json'``, ...) of bundle ``where``; refuse (exit 2)
    anything invalid, nested deeper than :data:`MAX_JSON_DEPTH` or holding an integer of more
    than :data:`MAX_INT_DIGITS` digits. ``NaN`` and ``Infinity`` parse as floats: the callers
    decide where they are allowed."""
    try:
        doc = json.loads(data, parse_int=_bounded_int)
    except _HugeIntError as exc:
        raise bundle_error(
            where, f"{what} holds an integer of {exc.digits:,} digits (the limit is {MAX_INT_DIGITS})"
        ) from None
    except RecursionError:
        raise bundle_error(where, f"{what} is nested deeper than {MAX_JSON_DEPTH} levels") from None
    except json.JSONDecodeError as exc:
        raise bundle_error(where, f"{what} is not JSON ({exc.msg}, line {exc.lineno})") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise bundle_error(where, f"{what} is not JSON ({type(exc).__name__})") from None
    if json_depth(doc) > MAX_JSON_DEPTH:
        raise bundle_error(where, f"{what} is nested deeper than {MAX_JSON_DEPTH} levels")
    return doc


def json_depth(doc: Any) -> int:
    """How deep arrays and objects nest in ``doc`` (a scalar is 0), without recursion."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(doc, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children: Any = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_JSON_DEPTH:
            return deepest  # no need to walk the rest of a bomb
        stack.extend((child, depth + 1) for child in children)
    return deepest
