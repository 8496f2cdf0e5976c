"""Shared CLI plumbing: error reporting and JSON/rich output helpers.

Every command is wrapped in :func:`friendly_errors`, so a :class:`PrsaError`
becomes one paragraph on stderr and ``typer.Exit(code)``. This works the same from
the console script and from ``typer.testing.CliRunner``.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ParamSpec, TypeVar

import typer

from prsa_cli.errors import PrsaError

if TYPE_CHECKING:
    from rich.console import Console

P = ParamSpec("P")
R = TypeVar("R")


def report_error(exc: PrsaError) -> None:
    """Print a user-facing error as one paragraph on stderr (no traceback)."""
    from rich.console import Console
    from rich.markup import escape

    # the message is user data (paths, "SR[train]"): escape it so rich shows it verbatim
    console = Console(stderr=True, soft_wrap=True)
    console.print(f"[bold red]error:[/] {escape(exc.message)}", highlight=False)


def friendly_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Turn :class:`PrsaError` into a readable message and its exit code."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except PrsaError as exc:
            report_error(exc)
            raise typer.Exit(exc.exit_code) from None

    return wrapper


def int_list(text: str, option: str, *, minimum: int, example: str) -> list[int]:
    """``"256,512"`` → ``[256, 512]``; anything else (or a value below ``minimum``) is an
    :class:`InputError` naming ``option`` with ``example`` as the fix."""
    from prsa_cli.errors import input_error

    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or any(v < minimum for v in values):
        raise input_error(
            None,
            option,
            f"'{text}' is not a comma-separated list of integers >= {minimum}",
            f"pass e.g. {option} {example}",
        )
    return values


def print_json(obj: Any) -> None:
    """Print one JSON document on stdout (no rich markup, machine-readable)."""
    typer.echo(json.dumps(obj, indent=2, sort_keys=False, default=str))


# Options shared by every command that resolves an experiment (train, sweep): one
# definition, so their names, short flags and help never drift apart.
SpecArgument = Annotated[Path, typer.Argument(help="Experiment spec file (TOML), e.g. experiments.toml.")]
ExpOption = Annotated[
    str | None,
    typer.Option("--exp", "-e", help="Experiment of the file to run (needed if it has several)."),
]
ConfigOption = Annotated[
    list[str] | None, typer.Option("--config", "-c", help="Run only this configuration (repeatable).")
]
SeedOption = Annotated[
    list[int] | None,
    typer.Option("--seed", "-s", help="Seed to run, replacing the spec's seeds (repeatable)."),
]
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a spec value: KEY.PATH=VALUE, VALUE in TOML syntax (repeatable)."),
]


def make_console() -> Console:
    """Rich output; when stdout is not a terminal (a pipe, a file, a test) tables are laid out 160 wide."""
    import sys

    from rich.console import Console

    return Console(width=None if sys.stdout.isatty() else 160)


def print_runs_page(out: Console, experiment: str) -> None:
    """Where to browse the runs: MLflow's runs table (not its GenAI view) of ``experiment``."""
    from prsa_cli.tracking.store import Store, is_embedded, runs_page_url, tracking_uri

    found = Store.open(create=False).experiment(experiment)
    if found is None:
        return
    hint = (
        f" (start the UI first: mlflow ui --backend-store-uri {tracking_uri()} --host 127.0.0.1 --port 5000)"
        if is_embedded(tracking_uri())
        else ""
    )
    out.print(f"runs: {runs_page_url(found.experiment_id)}{hint}", highlight=False, soft_wrap=True)
