"""``prsa sweep``: an experiment's configurations × seeds as parallel background jobs.

Only typer is imported here; the specs, MLflow, torch and Ray are imported inside the
command, so ``prsa --help`` stays fast.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from enum import StrEnum
from typing import Annotated, Any

import typer

from prsa_cli.cli.common import (
    ConfigOption,
    ExpOption,
    SeedOption,
    SetOption,
    SpecArgument,
    friendly_errors,
)

HELP = (
    "Train every configuration × seed of an experiment as parallel jobs, tracked in MLflow.\n\n"
    "The spec is validated first; the MLflow experiment and one parent run per configuration are "
    "created before any job starts. Finished jobs (same spec hash) are skipped. A job whose worker "
    "dies is retried from its last checkpoint. Ctrl-C checkpoints the running jobs (a second Ctrl-C "
    "kills them); continue with --resume.\n\n"
    "Workers log to MLFLOW_TRACKING_URI: across machines, a real `mlflow server`. docs/sweep.md "
    "says how to run on a Ray cluster and keep it closed."
)


class BackendChoice(StrEnum):
    local = "local"
    ray = "ray"


@contextmanager
def _ctrl_c(stop: threading.Event, force: threading.Event) -> Iterator[None]:
    """First Ctrl-C (or SIGTERM): running jobs checkpoint and stop. The second: kill them."""

    def handler(_signum: int, _frame: object) -> None:
        if stop.is_set():
            force.set()
        stop.set()

    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@friendly_errors
def sweep(
    spec: SpecArgument,
    exp: ExpOption = None,
    backend: Annotated[
        BackendChoice,
        typer.Option("--backend", "-b", help="local: a process pool on this machine; ray: a Ray cluster."),
    ] = BackendChoice.local,
    address: Annotated[
        str | None,
        typer.Option(
            "--address",
            help="Ray cluster to use (HOST:PORT, or 'auto'); default: a local instance on 127.0.0.1.",
        ),
    ] = None,
    max_parallel: Annotated[
        int | None,
        typer.Option("--max-parallel", "-j", min=1, help="Jobs at once (default: CPUs // --cpus-per-job)."),
    ] = None,
    cpus_per_job: Annotated[
        int | None,
        typer.Option(
            "--cpus-per-job", min=1, help="CPUs reserved per job (default: the spec's algorithm.threads)."
        ),
    ] = None,
    gpus_per_job: Annotated[
        float, typer.Option("--gpus-per-job", min=0.0, help="GPUs reserved per job (Ray only).")
    ] = 0.0,
    retries: Annotated[
        int,
        typer.Option("--retries", min=0, help="Retries of a job whose worker died, from its checkpoint."),
    ] = 2,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume", help="Continue unfinished runs from their checkpoints; finished ones are skipped."
        ),
    ] = False,
    evaluate: Annotated[
        bool,
        typer.Option("--eval", help="Also run `prsa eval` on each trained job (its spec's evaluation envs)."),
    ] = False,
    config: ConfigOption = None,
    seed: SeedOption = None,
    set_: SetOption = None,
) -> None:
    """Train every configuration × seed of an experiment as parallel jobs (see ``HELP``)."""
    import sys

    from rich.console import Console

    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.experiments.sweep import SweepOptions, run_sweep, summary_table

    resolved = load_experiment(spec, exp, overrides=set_ or (), seeds=seed, configurations=config)
    options = SweepOptions(
        backend="ray" if backend is BackendChoice.ray else "local",
        address=address,
        max_parallel=max_parallel,
        cpus_per_job=cpus_per_job,
        gpus_per_job=gpus_per_job,
        retries=retries,
        resume=resume,
        evaluate=evaluate,
    )
    console = Console(width=None if sys.stdout.isatty() else 160)
    stop, force = threading.Event(), threading.Event()
    with _ctrl_c(stop, force):
        result = run_sweep(resolved, options, console=console, stop=stop, force_stop=force)
    console.print(summary_table(result))
    if result.interrupted:
        console.print("interrupted: continue with the same command and --resume.", highlight=False)
        raise typer.Exit(130)
    if result.failed:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``prsa sweep`` at the top level."""
    app.command("sweep", help=HELP)(sweep)
