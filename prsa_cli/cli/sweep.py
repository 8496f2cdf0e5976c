"""``prsa sweep``: the configurations × seeds of one or several experiments as parallel background
jobs, in one pool; and its views (the plan, the live table or one line per change off a terminal,
and the summary).

Only typer is imported here; the specs, MLflow, torch and Ray are imported inside the
command, so ``prsa --help`` stays fast.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from enum import StrEnum
from typing import TYPE_CHECKING, Annotated

import typer

from prsa_cli.cli.common import (
    ConfigOption,
    SeedOption,
    SetOption,
    SpecArgument,
    friendly_errors,
    make_console,
)
from prsa_cli.tracking.tags import RunStatus

if TYPE_CHECKING:
    from rich.console import Console, RenderableType

    from prsa_cli.experiments.spec import ExperimentSpec
    from prsa_cli.experiments.sweep import JobState, SweepOptions, SweepResult

HELP = (
    "Train every configuration × seed of one or several experiments (--exp A --exp B, or --all) as "
    "parallel jobs in one pool, tracked in MLflow.\n\n"
    "Every spec is validated first; the MLflow experiments and one parent run per configuration are "
    "created before any job starts. A job that takes its policy from another (policy_from) waits for "
    "it; among the others the longest expected starts first (the plan is printed before). "
    "Finished jobs (same spec hash) are skipped. A job whose worker "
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
    from prsa_cli.signals import on_stop_signals

    def handler(_signum: int, _frame: object) -> None:
        if stop.is_set():
            force.set()
        stop.set()

    with on_stop_signals(handler):
        yield


ExpsOption = Annotated[
    list[str] | None,
    typer.Option(
        "--exp", "-e", help="Experiment of the file to sweep (repeatable: one pool for all of them)."
    ),
]
AllOption = Annotated[
    bool, typer.Option("--all", help="Sweep every experiment of the file in one pool (jobs shared once).")
]


class OrderChoice(StrEnum):
    longest = "longest"
    spec = "spec"


OrderOption = Annotated[
    OrderChoice,
    typer.Option(
        "--order",
        help="longest: the longest expected job first (a policy_from job after its source); "
        "spec: the specs' order. Results do not depend on it.",
    ),
]
DryRunOption = Annotated[
    bool,
    typer.Option(
        "--dry-run", help="Print the plan and its expected makespan, then stop; nothing is created."
    ),
]
BackendOption = Annotated[
    BackendChoice,
    typer.Option("--backend", "-b", help="local: a process pool on this machine; ray: a Ray cluster."),
]
AddressOption = Annotated[
    str | None,
    typer.Option(
        "--address", help="Ray cluster to use (HOST:PORT, or 'auto'); default: a local instance on 127.0.0.1."
    ),
]
MaxParallelOption = Annotated[
    int | None,
    typer.Option("--max-parallel", "-j", min=1, help="Jobs at once (default: CPUs // --cpus-per-job)."),
]
CpusPerJobOption = Annotated[
    int | None,
    typer.Option(
        "--cpus-per-job", min=1, help="CPUs reserved per job (default: the spec's algorithm.threads)."
    ),
]
GpusPerJobOption = Annotated[
    float, typer.Option("--gpus-per-job", min=0.0, help="GPUs reserved per job (Ray only).")
]
RetriesOption = Annotated[
    int, typer.Option("--retries", min=0, help="Retries of a job whose worker died, from its checkpoint.")
]
ResumeOption = Annotated[
    bool,
    typer.Option(
        "--resume", help="Continue unfinished runs from their checkpoints; finished ones are skipped."
    ),
]
EvalOption = Annotated[
    bool,
    typer.Option("--eval", help="Also run `prsa eval` on each trained job (its spec's evaluation envs)."),
]


@friendly_errors
def sweep(
    spec: SpecArgument,
    exp: ExpsOption = None,
    all_: AllOption = False,
    order: OrderOption = OrderChoice.longest,
    dry_run: DryRunOption = False,
    backend: BackendOption = BackendChoice.local,
    address: AddressOption = None,
    max_parallel: MaxParallelOption = None,
    cpus_per_job: CpusPerJobOption = None,
    gpus_per_job: GpusPerJobOption = 0.0,
    retries: RetriesOption = 2,
    resume: ResumeOption = False,
    evaluate: EvalOption = False,
    config: ConfigOption = None,
    seed: SeedOption = None,
    set_: SetOption = None,
) -> None:
    """Train every configuration × seed of the experiments as parallel jobs (see ``HELP``)."""
    from prsa_cli.experiments.sweep import SweepOptions, load_experiments

    resolved = load_experiments(
        spec, exp, every=all_, overrides=set_ or (), seeds=seed, configurations=config
    )
    options = SweepOptions(
        backend="ray" if backend is BackendChoice.ray else "local",
        address=address,
        max_parallel=max_parallel,
        cpus_per_job=cpus_per_job,
        gpus_per_job=gpus_per_job,
        retries=retries,
        resume=resume,
        evaluate=evaluate,
        order="spec" if order is OrderChoice.spec else "longest",
    )
    if dry_run:
        _print_plan_only(resolved, options)
        return
    _run_and_report(resolved, options)


def _print_plan_only(resolved: Sequence[ExperimentSpec], options: SweepOptions) -> None:
    """The plan on ``--max-parallel`` slots, or as many as this machine's pool would have."""
    from prsa_cli.experiments.sweep.backends import local_slots
    from prsa_cli.experiments.sweep.driver import expect_makespan, plan

    result, cpus = plan(resolved, options)
    expect_makespan(result, local_slots(options, cpus, len(result.queue)))
    make_console().print(plan_table(result))


def _run_and_report(resolved: Sequence[ExperimentSpec], options: SweepOptions) -> None:
    """The sweep with its live view; Ctrl-C stops it (twice: kills the workers). Exit 130 / 1."""
    from prsa_cli.experiments.sweep import run_sweep

    console = make_console()
    stop, force = threading.Event(), threading.Event()
    with _ctrl_c(stop, force):
        result = run_sweep(
            resolved,
            options,
            view=lambda r: live_view(console, r),
            on_plan=lambda r: console.print(plan_table(r)) if r.queue else None,
            stop=stop,
            force_stop=force,
        )
    console.print(summary_table(result))
    if result.interrupted:
        console.print("interrupted: continue with the same command and --resume.", highlight=False)
        raise typer.Exit(130)
    if result.failed:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    """Add ``prsa sweep`` at the top level."""
    app.command("sweep", help=HELP)(sweep)


# =========================================================================== views
_GROUP = {
    "cancelled": "queued",
    RunStatus.FINISHED: "done",
    "skipped": "done",
    RunStatus.KILLED: "failed",
    RunStatus.FAILED: "failed",
}
_STYLE = {
    "running": "cyan",
    RunStatus.FINISHED: "green",
    "skipped": "green",
    RunStatus.FAILED: "red",
    RunStatus.KILLED: "magenta",
}


def _counts(states: Sequence[JobState]) -> dict[str, int]:
    out = {"queued": 0, "running": 0, "done": 0, "failed": 0}
    for s in states:
        out[_GROUP.get(s.status, s.status)] += 1
    return out


def _sr(value: float | None) -> str:
    return "" if value is None else f"{value * 100:.0f}%"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f}"


def plan_table(result: SweepResult) -> RenderableType:
    """The queue in the order its jobs are taken, with their expected minutes, under one line with
    the expected makespan (a list schedule of those minutes on the slots, not a timing)."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    done = len(result.jobs) - len(result.queue)
    by_hash = {s.job.spec_hash: s.job.name for s in result.jobs}
    head = (
        f"plan: {len(result.queue)} job(s) to run ({done} done already) on {result.slots} slot(s); "
        f"expected makespan {_minutes(result.expected_makespan_s)} min "
        f"(in spec order {_minutes(result.spec_order_makespan_s)} min)"
    )
    table = Table()
    for col in ("#", "job", "expected min", "from", "waits for"):
        table.add_column(col, justify="right" if col in ("#", "expected min") else "left")
    for i, s in enumerate(result.queue, 1):
        waits = ", ".join(by_hash[h] for h in s.waits_for if h in by_hash)
        table.add_row(str(i), s.job.name, _minutes(s.expected.seconds), s.expected.source, waits)
    return Group(Text(head), table)


def progress_table(result: SweepResult) -> RenderableType:
    """The live view: job counts in the title, one row per job."""
    from rich.table import Table

    c = _counts(result.jobs)
    table = Table(
        title=f"sweep {result.experiment} on {result.description}: {c['queued']} queued · "
        f"{c['running']} running · {c['done']} done · {c['failed']} failed"
    )
    for col in ("job", "state", "attempt", "steps", "last eval SR", "run id"):
        table.add_column(col)
    for s in result.jobs:
        total = f"{s.steps:,} / {s.total_steps:,}" if s.total_steps else "eval only"
        table.add_row(
            s.job.name,
            f"[{_STYLE.get(s.status, 'white')}]{s.status}[/]",
            str(s.attempts),
            total,
            _sr(s.last_sr),
            (s.run_id or "")[:12],
        )
    return table


@contextmanager
def live_view(console: Console | None, result: SweepResult) -> Iterator[Callable[[], None]]:
    """A live table on a terminal; otherwise one line per change of a job's state."""
    if console is not None and console.is_terminal:
        from rich.live import Live

        with Live(progress_table(result), console=console, refresh_per_second=2, transient=True) as live:
            yield lambda: live.update(progress_table(result))
        return
    seen = {id(s): (s.status, s.attempts) for s in result.jobs}

    def report() -> None:
        for s in result.jobs:
            now = (s.status, s.attempts)
            if seen[id(s)] == now:
                continue
            seen[id(s)] = now
            if console is not None:
                note = f" ({s.message.splitlines()[0]})" if s.message else ""
                where = f"step {s.steps:,}"
                if s.status == "running" and s.job.resume_run_id:  # its step is known once it reports
                    where = f"resuming run {s.job.resume_run_id[:12]} from its last checkpoint"
                console.print(
                    f"{s.job.name}: {s.status} (attempt {s.attempts}, {where}){note}", highlight=False
                )

    if console is not None:
        console.print(f"sweep {result.experiment} on {result.description}", highlight=False)
    yield report
    report()


def summary_table(result: SweepResult) -> RenderableType:
    """The table printed at the end of a sweep."""
    from rich.table import Table

    c = _counts(result.jobs)
    title = (
        f"sweep {result.experiment}: {c['done']} done, {c['failed']} failed"
        + (f", {c['queued']} not started" if c["queued"] else "")
        + f" in {result.wall_s:,.0f} s"
    )
    table = Table(title=title)
    several = len(result.experiments) > 1
    for col in ("configuration", "seed", "status", "attempts", "steps", "last eval SR", "run id", "note"):
        table.add_column(col)
    if any(s.eval_run for s in result.jobs):
        table.add_column("eval run")
    for s in result.jobs:
        status = "not started" if s.status in ("queued", "cancelled") else s.status
        row = [
            f"{s.experiment}/{s.job.configuration}" if several else s.job.configuration,
            str(s.job.seed),
            f"[{_STYLE.get(status, 'white')}]{status}[/]",
            str(s.attempts),
            f"{s.steps:,}",
            _sr(s.last_sr),
            s.run_id or "",
            (s.message.splitlines()[0] if s.message else "")[:80],
        ]
        if any(j.eval_run for j in result.jobs):
            row.append(s.eval_run or "")
        table.add_row(*row)
    return table
