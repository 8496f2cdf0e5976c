"""User-facing errors.

Every problem a user can fix (a malformed spec, world, map, run id or checkpoint)
is raised as a :class:`PrsaError` subclass whose message is one readable paragraph
naming the file, the field, what is wrong and how to fix it. The CLI turns these
into a message on stderr and an exit code; nothing deeper ever shows a traceback.
"""

from __future__ import annotations

from pathlib import Path


class PrsaError(Exception):
    """An error the user can act on. ``exit_code`` is what the CLI exits with."""

    exit_code: int = 1

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class InputError(PrsaError):
    """Bad input: a malformed spec, world, map, parameter or command-line value (exit 2)."""

    exit_code = 2


class NotFoundError(PrsaError):
    """A run id, checkpoint or file that does not exist (exit 1)."""

    exit_code = 1


class CheckpointError(PrsaError):
    """A checkpoint that cannot be used: corrupt, wrong version, other spec (exit 1)."""

    exit_code = 1


class TrainingError(PrsaError):
    """Training had to stop, e.g. on a non-finite loss (exit 1)."""

    exit_code = 1


def input_error(
    source: str | Path | None, field: str | None, problem: str, fix: str | None = None
) -> InputError:
    """Build an :class:`InputError` with the standard ``file: field: problem. fix`` shape."""
    where = []
    if source is not None:
        where.append(str(source))
    if field:
        where.append(f"field '{field}'")
    head = ", ".join(where)
    text = f"{head}: {problem}" if head else problem
    if fix:
        text = f"{text.rstrip('.')}. Fix: {fix}"
    return InputError(text)
