"""Top-level experiment commands: train, runs, resume, schema and validate (and the registry of
``eval``, ``table``, ``cost`` and ``claims``, which live in their own modules).

Only typer is imported here; pydantic specs, torch, mlflow and the simulator are
imported inside the command that needs them, so ``prsa --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from prsa_cli.cli.common import (
    ConfigOption,
    ExpOption,
    SeedOption,
    SetOption,
    SpecArgument,
    friendly_errors,
    make_console,
    print_json,
    print_runs_page,
)
from prsa_cli.tracking.tags import Mode, RunStatus, RunType

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rich.console import Console
    from rich.table import Table

    from prsa_cli.experiments.run_result import RunResult
    from prsa_cli.experiments.spec import ExperimentSpec
    from prsa_cli.tracking.runs import RunRow


# =========================================================================== train
@friendly_errors
def train(
    spec: SpecArgument,
    exp: ExpOption = None,
    config: ConfigOption = None,
    seed: SeedOption = None,
    set_: SetOption = None,
    force: Annotated[
        bool, typer.Option("--force", help="Train again even when a finished run has the same spec hash.")
    ] = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Validate and print the runs it would start; write nothing.")
    ] = False,
) -> None:
    """Train every configuration × seed of one experiment, tracked in MLflow.

    The spec is validated completely first: an invalid spec exits with code 2 and
    creates no run. A finished run with the same spec hash is skipped (see --force).
    Classical planners (algorithm apf / movebase) are recorded as evaluation-only runs.
    SIGINT / SIGTERM write a checkpoint and mark the run KILLED; continue it with
    ``prsa resume --run ID``.
    """
    from prsa_cli.experiments.spec import load_experiment

    resolved = load_experiment(spec, exp, overrides=set_ or (), seeds=seed, configurations=config)
    console = make_console()
    if dry_run:
        _print_plan(console, resolved)
        return
    from prsa_cli.experiments.training import train_experiment

    results = train_experiment(resolved, force=force, console=console)
    _print_results(console, results)
    print_runs_page(console, resolved.tracking_name)
    _exit_on_failure(results)


def _print_plan(console: Console, spec: ExperimentSpec) -> None:
    from rich.table import Table

    n_conf, n_seeds = len(spec.configurations), len(spec.seeds)
    table = Table(title=f"experiment {spec.name}: {n_conf} configuration(s) × {n_seeds} seed(s)")
    for col in ("configuration", "algorithm", "state", "reward", "steps", "evaluation", "config hash"):
        table.add_column(col)
    for config in spec.configurations:
        run = spec.runs()[spec.configurations.index(config) * n_seeds]
        steps = "eval only" if config.evaluation_only else f"{config.training.total_steps:,}"
        envs = ",".join(s.label for s in config.evaluation.envs)
        table.add_row(
            config.display,
            config.algorithm.kind,
            config.observation.kind,
            config.reward.kind,
            steps,
            f"{envs} ×{config.evaluation.episodes}",
            run.config_hash[:12],
        )
    console.print(table)
    console.print(
        f"seeds: {', '.join(map(str, spec.seeds))}; MLflow experiment: {spec.tracking_name}", highlight=False
    )


def _print_results(console: Console, results: list[Any]) -> None:
    from rich.table import Table

    table = Table(title="runs")
    for col in ("run id", "configuration", "seed", "status", "steps", "last eval SR"):
        table.add_column(col)
    for r in results:
        sr = "" if r.last_sr is None else f"{r.last_sr * 100:.0f}%"
        table.add_row(r.run_id, r.configuration, str(r.seed), r.status, f"{r.steps:,}", sr)
    console.print(table)


# =========================================================================== runs
@friendly_errors
def runs(
    exp: Annotated[
        str | None, typer.Option("--exp", "-e", help="Only runs of this MLflow experiment.")
    ] = None,
    all_: Annotated[
        bool, typer.Option("--all", "-a", help="Also list configuration (parent) and evaluation runs.")
    ] = False,
    json_: Annotated[bool, typer.Option("--json", help="Print JSON instead of a rich table.")] = False,
) -> None:
    """List the tracked runs: status, experiment, configuration, seed, spec hash and metrics.

    A RUNNING run whose process is gone (killed, crashed machine) shows as "stale";
    continue it with ``prsa resume --run ID``.
    """
    from prsa_cli.tracking.runs import all_runs, run_row
    from prsa_cli.tracking.store import Store

    store = Store.open(create=False)
    rows = [run_row(r) for r in all_runs(store, experiments=[exp] if exp else None)]
    if not all_:
        rows = [r for r in rows if r.run_type == RunType.TRAIN]
    if json_:
        print_json([r.as_json() for r in rows])
        return
    make_console().print(_runs_view(store.uri, rows))


STATUS_STYLES: dict[str, str] = {
    RunStatus.FINISHED: "green",
    RunStatus.RUNNING: "cyan",
    RunStatus.STALE: "bold yellow",
    RunStatus.KILLED: "magenta",
    RunStatus.FAILED: "red",
}
RUNS_COLUMNS = ("run id", "status", "experiment", "configuration", "seed", "type", "step", "wall time",
                "spec hash", "metrics")  # fmt: skip


def _runs_view(uri: str, rows: Sequence[RunRow]) -> Table:
    """``prsa runs`` as a rich table, statuses coloured."""
    from rich.table import Table

    view = Table(title=f"runs in {uri}")
    for col in RUNS_COLUMNS:
        view.add_column(col, no_wrap=col in ("run id", "status"))
    modes: dict[str, str] = {Mode.EVALUATION_ONLY: " (eval-only)", Mode.REUSED: " (reused)"}
    for r in rows:
        view.add_row(
            r.run_id,
            f"[{STATUS_STYLES.get(r.status, 'white')}]{r.status}[/]",
            r.experiment,
            r.configuration,
            r.seed,
            r.run_type + modes.get(r.mode, ""),
            "" if r.step is None else f"{r.step:,}",
            "" if r.duration_s is None else f"{r.duration_s / 60:.1f} min",
            r.spec_hash[:12],
            _metrics_text(r.metrics),
        )
    return view


def _metrics_text(metrics: dict[str, float]) -> str:
    """The few metrics that say how a run is doing: evaluation SR(s), steps/s."""
    parts = []
    for key, value in sorted(metrics.items()):
        if key.endswith("/SR") and key.count("/") <= 2:
            env = key.removeprefix("eval/").removesuffix("/SR")
            parts.append(f"SR({env}) {value * 100:.0f}%")
    if "charts/SPS" in metrics:
        parts.append(f"{metrics['charts/SPS']:,.0f} steps/s")
    return ", ".join(parts)


# =========================================================================== resume
@friendly_errors
def resume(
    run: Annotated[
        str, typer.Option("--run", "-r", help="Id (or unique prefix) of the training run to continue.")
    ],
    checkpoint: Annotated[
        Path | None,
        typer.Option(
            "--checkpoint", help="Resume from this checkpoint file instead of the newest local one."
        ),
    ] = None,
) -> None:
    """Continue a KILLED, FAILED or stale training run from its last checkpoint.

    The checkpoints (with the replay buffer) are local: runs/local/RUN_ID/checkpoints.
    A truncated or corrupt newest checkpoint is refused; --checkpoint picks an older one.
    """
    from prsa_cli.experiments.resume import resume_run

    console = make_console()
    result = resume_run(run, checkpoint=checkpoint, console=console)
    _print_results(console, [result])
    _exit_on_failure([result])


def _exit_on_failure(results: Sequence[RunResult]) -> None:
    """Exit 130 when a run was interrupted (it is resumable), 1 when one failed."""
    if any(r.status == RunStatus.KILLED for r in results):
        raise typer.Exit(130)
    if any(r.status == RunStatus.FAILED for r in results):
        raise typer.Exit(1)


# =========================================================================== schema / validate
@friendly_errors
def schema() -> None:
    """Print the JSON schema of a resolved experiment spec."""
    from prsa_cli.experiments.spec import spec_json_schema

    print_json(spec_json_schema())


@friendly_errors
def validate(
    spec: Annotated[Path, typer.Argument(help="Experiment spec file (TOML).")],
    exp: Annotated[
        list[str] | None, typer.Option("--exp", "-e", help="Experiment to check (repeatable; default all).")
    ] = None,
) -> None:
    """Validate experiments of a spec file and print what each expands to; writes nothing."""
    from prsa_cli.experiments.spec import experiment_names, load_experiment

    console = make_console()
    for name in exp or experiment_names(spec):
        _print_plan(console, load_experiment(spec, name))


def register(app: typer.Typer) -> None:
    """Add the experiment commands at the top level of ``prsa``."""
    from prsa_cli.cli.evaluate import evaluate
    from prsa_cli.cli.reports import claims, cost, table

    app.command("train")(train)
    app.command("eval")(evaluate)
    app.command("table")(table)
    app.command("runs")(runs)
    app.command("cost")(cost)
    app.command("claims")(claims)
    app.command("resume")(resume)
    app.command("schema")(schema)
    app.command("validate")(validate)
