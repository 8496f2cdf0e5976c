"""Top-level experiment commands: train, eval, table, runs, resume, schema and validate.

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
    print_json,
)

if TYPE_CHECKING:
    from rich.console import Console

    from prsa_cli.experiments.spec import ExperimentSpec


def _console() -> Console:
    """Rich output; when stdout is not a terminal (a pipe, a file, a test) tables are laid out 160 wide."""
    import sys

    from rich.console import Console

    return Console(width=None if sys.stdout.isatty() else 160)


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
    console = _console()
    if dry_run:
        _print_plan(console, resolved)
        return
    from prsa_cli.experiments.training import train_experiment

    results = train_experiment(resolved, force=force, console=console)
    _print_results(console, results)
    _print_runs_page(console, resolved.tracking_name)
    interrupted = [r for r in results if r.status == "KILLED"]
    if interrupted:
        raise typer.Exit(130)
    if any(r.status == "FAILED" for r in results):
        raise typer.Exit(1)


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


# =========================================================================== eval
ModelOption = Annotated[
    str | None,
    typer.Option(
        "--model", "-m", help="Evaluate a shipped policy (prsa policies list) or a .safetensors policy file."
    ),
]
ModelOutOption = Annotated[
    Path | None,
    typer.Option("--out", "-o", help="With --model: write records, trajectories and figures here."),
]
ShieldOption = Annotated[
    str | None,
    typer.Option(
        "--shield",
        help="on: pass every action through the safety shield (docs/safety.md); off: without it "
        "(default: off for --model, the spec's evaluation.shield for runs).",
    ),
]
GuideOption = Annotated[
    str | None,
    typer.Option(
        "--guide",
        help="map: a learned policy drives to sub-goals on the map's global plan (docs/safety.md); none: "
        "it does not (default: none for --model, the spec's evaluation.guide for runs).",
    ),
]
ModelLogOption = Annotated[
    bool,
    typer.Option("--log", help="With --model: also record the evaluation in MLflow (experiment 'policies')."),
]


@friendly_errors
def evaluate(
    run: Annotated[
        list[str] | None,
        typer.Option(
            "--run",
            "-r",
            help="Run to evaluate (repeatable): a training run id (or unique prefix), a configuration run "
            "(all its seeds), or 'latest' (every configuration and seed of the experiment trained last).",
        ),
    ] = None,
    exp: Annotated[
        str | None,
        typer.Option("--exp", "-e", help="Evaluate the latest finished runs of this MLflow experiment."),
    ] = None,
    envs: Annotated[
        str,
        typer.Option(
            "--envs", help="'all' (the spec's evaluation envs) or a comma list: train,senv1,denv0@0.2."
        ),
    ] = "all",
    map_: Annotated[
        Path | None,
        typer.Option("--map", help="Evaluate on this ROS map (YAML) or world (TOML) file instead of --envs."),
    ] = None,
    episodes: Annotated[
        int | None, typer.Option("--episodes", "-n", min=1, help="Tasks per env (default: the spec's).")
    ] = None,
    task_seed: Annotated[
        int | None, typer.Option("--task-seed", min=0, help="Seed of the task lists (default: the spec's).")
    ] = None,
    model: ModelOption = None,
    out: ModelOutOption = None,
    log: ModelLogOption = False,
    shield: ShieldOption = None,
    guide: GuideOption = None,
) -> None:
    """Evaluate runs on each env's fixed task list with the deterministic policy.

    Logs an evaluation run under each training run: per-episode records (CSV and
    JSON), trajectories, summary metrics and tables (CSV, Markdown). Prints a table.
    With --model, evaluates a policy file instead, without any run (unless --log).
    """
    from prsa_cli.errors import InputError
    from prsa_cli.experiments.tracked_evaluation import evaluate_runs

    if model is not None:
        if run or exp:
            raise InputError(
                "--model evaluates a policy file; it does not take --run or --exp. Fix: drop one."
            )
        guided = guide_mode(guide or "none")
        shielded = on_off(shield or "off", "--shield")
        _evaluate_model(model, envs, map_, episodes, task_seed, out, log, shielded, guided)
        return
    if out is not None or log:
        raise InputError("--out and --log go with --model. Fix: drop them, or give --model NAME.")
    if not run and not exp:
        raise InputError(
            "give --run ID (repeatable), --exp NAME or --model NAME. Fix: see prsa runs for run ids."
        )
    console = _console()
    results = evaluate_runs(
        run_ids=run or [],
        experiment=exp,
        envs=envs,
        map_file=map_,
        episodes=episodes,
        task_seed=task_seed,
        console=console,
        shield=None if shield is None else on_off(shield, "--shield"),
        guide=None if guide is None else guide_mode(guide),
    )
    for result in results:
        console.print(result.table)
    for experiment in dict.fromkeys(r.experiment for r in results if r.experiment):
        _print_runs_page(console, experiment)


def on_off(value: str, option: str) -> bool:
    from prsa_cli.errors import InputError

    if value not in ("on", "off"):
        raise InputError(f"{option} {value}: say on or off.")
    return value == "on"


def guide_mode(value: str) -> bool:
    from prsa_cli.errors import InputError

    if value not in ("map", "none"):
        raise InputError(f"--guide {value}: say map (sub-goals on the map's global plan) or none.")
    return value == "map"


def _evaluate_model(
    model: str,
    envs: str,
    map_: Path | None,
    episodes: int | None,
    task_seed: int | None,
    out: Path | None,
    log: bool,
    shield: bool,
    guide: bool,
) -> None:
    from prsa_cli.evaluation.policy_file import evaluate_policy_file
    from prsa_cli.experiments.tracked_evaluation import POLICIES_EXPERIMENT, log_policy_evaluation
    from prsa_cli.policies import resolve

    policy = resolve(model)
    console = _console()
    if log and (shield or guide):
        from prsa_cli.errors import InputError

        raise InputError(
            "--log records plain evaluations only, for now. Fix: drop --shield/--guide or --log."
        )
    if log:
        eval_run = log_policy_evaluation(
            policy, envs=envs, map_file=map_, episodes=episodes, task_seed=task_seed, console=console
        )
        console.print(
            f"logged evaluation run {eval_run} in MLflow experiment '{POLICIES_EXPERIMENT}'", highlight=False
        )
        _print_runs_page(console, POLICIES_EXPERIMENT)
        return
    result = evaluate_policy_file(
        policy, envs=envs, map_file=map_, episodes=episodes, task_seed=task_seed, out=out, console=console,
        shield=shield, guide=guide,
    )  # fmt: skip
    console.print(result.table)
    for label, values in result.per_env.items() if shield else ():
        console.print(
            f"shield on {label}: intervened on {100 * values['shield_rate']:.1f} % of the steps, "
            f"mean change of action {values['shield_change']:.3f}",
            highlight=False,
        )
    if out is not None:
        console.print(f"wrote records, trajectories and figures under {out}", highlight=False)


def _print_runs_page(console: Console, experiment: str) -> None:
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
    console.print(f"runs: {runs_page_url(found.experiment_id)}{hint}", highlight=False, soft_wrap=True)


# =========================================================================== table
@friendly_errors
def table(
    which: Annotated[str, typer.Argument(help="Paper table number (3, 4, 10, 11) or an experiment name.")],
    spec: Annotated[
        Path | None,
        typer.Option(
            "--spec", help="Spec file giving the table layout (default: ./experiments.toml if present)."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Folder for the .md, .csv and .tex files (default runs/reports)."),
    ] = None,
    json_: Annotated[
        bool, typer.Option("--json", help="Print the table as JSON instead of a rich table.")
    ] = False,
) -> None:
    """Build a table of the paper from the tracked evaluation runs.

    Numbers come only from the per-episode records logged in MLflow, aggregated
    over seeds as mean ± std and IQM with a bootstrap 95% CI. Writes Markdown, CSV
    and LaTeX files.
    """
    from prsa_cli.reporting.tables import make_table

    result, written = make_table(which, spec_file=spec, out_dir=out)
    if json_:
        print_json({**result.as_json(), "files": [str(p) for p in written]})
        return
    console = _console()
    console.print(result.to_rich())
    for path in written:
        console.print(f"wrote {path}", highlight=False)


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
        rows = [r for r in rows if r.run_type == "train"]
    if json_:
        print_json([r.as_json() for r in rows])
        return
    from rich.table import Table

    styles = {
        "FINISHED": "green",
        "RUNNING": "cyan",
        "stale": "bold yellow",
        "KILLED": "magenta",
        "FAILED": "red",
    }
    view = Table(title=f"runs in {store.uri}")
    for col in (
        "run id",
        "status",
        "experiment",
        "configuration",
        "seed",
        "type",
        "step",
        "wall time",
        "spec hash",
        "metrics",
    ):
        view.add_column(col, no_wrap=col in ("run id", "status"))
    for r in rows:
        kind = r.run_type + {"evaluation-only": " (eval-only)", "reused": " (reused)"}.get(r.mode, "")
        step = "" if r.step is None else f"{r.step:,}"
        view.add_row(
            r.run_id,
            f"[{styles.get(r.status, 'white')}]{r.status}[/]",
            r.experiment,
            r.configuration,
            r.seed,
            kind,
            step,
            "" if r.duration_s is None else f"{r.duration_s / 60:.1f} min",
            r.spec_hash[:12],
            _metrics_text(r.metrics),
        )
    _console().print(view)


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


# =========================================================================== cost
@friendly_errors
def cost(
    exp: Annotated[
        list[str] | None, typer.Option("--exp", "-e", help="Only these MLflow experiments (repeatable).")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Also write the table as Markdown here.")
    ] = None,
    json_: Annotated[bool, typer.Option("--json", help="Print JSON instead of a rich table.")] = False,
) -> None:
    """Wall time of the finished runs per configuration, from each run's own start and end times.

    Training and evaluation are summed separately; a run that reused another run's policy
    (policy_from) took no training and is only counted.
    """
    from prsa_cli.reporting.cost import cost_markdown, costs, totals
    from prsa_cli.tracking.store import Store

    rows = costs(Store.open(create=False), exp)
    if out is not None:
        from prsa_cli.fileio import atomic_write

        atomic_write(out, cost_markdown(rows))
    if json_:
        print_json({"rows": [r.as_json() for r in rows], "total": totals(rows).as_json()})
        return
    from rich.table import Table

    view = Table(title="wall time of the finished runs (minutes)")
    for col in (
        "experiment",
        "configuration",
        "trained",
        "reused",
        "train wall",
        "train CPU",
        "evals",
        "eval wall",
    ):
        view.add_column(col, justify="left" if col in ("experiment", "configuration") else "right")
    for r in [*rows, totals(rows)]:
        view.add_row(
            r.experiment,
            r.configuration,
            str(r.trained),
            str(r.reused),
            f"{r.train_s / 60:.1f}",
            f"{r.train_cpu_s / 60:.1f}",
            str(r.evaluations),
            f"{r.eval_s / 60:.1f}",
        )
    _console().print(view)
    if out is not None:
        _console().print(f"wrote {out}", highlight=False)


# =========================================================================== claims
@friendly_errors
def claims(
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Also write the claims as Markdown here.")
    ] = None,
    json_: Annotated[bool, typer.Option("--json", help="Print JSON instead of a summary.")] = False,
) -> None:
    """Check the paper's claims against the tracked runs: each comparison with its 95 % CI
    over seeds, and a verdict (reproduced, not reproduced, mixed, or pending while runs are
    missing) by one rule for all claims (see prsa_cli/experiments/claims.py)."""
    from prsa_cli.reporting.claims import check_claims, claims_markdown
    from prsa_cli.tracking.store import Store

    results = check_claims(Store.open(create=False))
    if out is not None:
        from prsa_cli.fileio import atomic_write

        atomic_write(out, claims_markdown(results))
    if json_:
        print_json([r.as_json() for r in results])
        return
    console = _console()
    for r in results:
        console.print(f"{r.claim.key}: [bold]{r.verdict}[/]" + (f" ({r.magnitude})" if r.magnitude else ""))
    if out is not None:
        console.print(f"wrote {out}", highlight=False)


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

    console = _console()
    result = resume_run(run, checkpoint=checkpoint, console=console)
    _print_results(console, [result])
    if result.status == "KILLED":
        raise typer.Exit(130)
    if result.status == "FAILED":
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

    console = _console()
    for name in exp or experiment_names(spec):
        _print_plan(console, load_experiment(spec, name))


def register(app: typer.Typer) -> None:
    """Add the experiment commands at the top level of ``prsa``."""
    app.command("train")(train)
    app.command("eval")(evaluate)
    app.command("table")(table)
    app.command("runs")(runs)
    app.command("cost")(cost)
    app.command("claims")(claims)
    app.command("resume")(resume)
    app.command("schema")(schema)
    app.command("validate")(validate)
