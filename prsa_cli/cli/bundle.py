"""``prsa export`` and ``prsa import``: runs as a self-contained bundle file."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from prsa_cli.cli.common import friendly_errors, print_json

if TYPE_CHECKING:
    from prsa_cli.tracking.bundle import ExportReport


@friendly_errors
def export(
    out: Annotated[
        Path,
        typer.Argument(help="Bundle file to write (.zip), or an existing folder (then NAME[-CONFIG].zip)."),
    ],
    exp: Annotated[str, typer.Option("--exp", "-e", help="The MLflow experiment to export (see prsa runs).")],
    config: Annotated[
        list[str] | None,
        typer.Option("--config", "-c", help="Only these configurations (repeat the option for several)."),
    ] = None,
    run: Annotated[
        list[str] | None,
        typer.Option("--run", "-r", help="Only these runs, with their parents and evaluations (repeatable)."),
    ] = None,
    full: Annotated[
        bool,
        typer.Option(
            "--full",
            help="Also the critics, optimizers, milestone policies and the newest local checkpoint with its "
            "replay buffer (large); by default the policy travels as the actor alone.",
        ),
    ] = False,
    newest_evals: Annotated[
        bool,
        typer.Option(
            "--newest-evals",
            help="Only the evaluations the tables read: per training run, the newest finished one of "
            "each env. Evaluations superseded by a later one of the same envs stay behind.",
        ),
    ] = False,
    json_: Annotated[bool, typer.Option("--json", help="Print what was written as JSON.")] = False,
) -> None:
    """Write finished runs of one experiment as a versioned bundle: specs, params, tags,
    status, metric histories, evaluation records and trajectories, and the final policies.

    Runs still running are left out (and named). The file is written atomically, and the
    same runs always give the same bytes.
    """
    from prsa_cli.tracking.bundle import export_runs

    report = export_runs(
        exp, out, configurations=config or (), run_ids=run or (), full=full, newest_evals=newest_evals
    )
    _print_export(report, json_)


def _print_export(report: ExportReport, json_: bool) -> None:
    if json_:
        print_json(
            {
                "path": str(report.path),
                "experiment": report.experiment,
                "runs": report.runs,
                "skipped_unfinished": report.skipped_unfinished,
                "bytes": report.bytes,
            }
        )
        return
    from rich.console import Console

    console = Console()
    counts = ", ".join(f"{n} {kind}" for kind, n in sorted(report.runs.items()))
    console.print(f"wrote {report.path}: {counts} run(s), {report.bytes / 1e6:.2f} MB", highlight=False)
    if report.skipped_unfinished:
        console.print(
            f"left out {len(report.skipped_unfinished)} unfinished run(s): "
            + ", ".join(report.skipped_unfinished),
            highlight=False,
        )


@friendly_errors
def import_(
    bundles: Annotated[list[Path], typer.Argument(help="Bundle files written by prsa export.")],
    json_: Annotated[bool, typer.Option("--json", help="Print what was imported as JSON.")] = False,
) -> None:
    """Load bundles into the current tracking store (embedded, or MLFLOW_TRACKING_URI).

    Every bundle is checked whole first; a bad one (corrupt, truncated, another format
    version, an unsafe path, a symlink, a pickle, an oversized member, a field MLflow
    would refuse) is refused with exit 2 and nothing is written. If a write fails, the
    store is put back as it was. Runs already in the store are not imported again.
    """
    from prsa_cli.tracking.bundle_import import describe, import_bundles

    reports = import_bundles(bundles)
    if json_:
        print_json({"bundles": [describe(r) for r in reports]})
        return
    from rich.console import Console

    console = Console()
    for report in reports:
        made = ", ".join(f"{n} {kind}" for kind, n in sorted(report.imported.items())) or "no"
        console.print(
            f"{report.bundle}: imported {made} run(s); {report.already_there} already in the store",
            highlight=False,
        )


def register(app: typer.Typer) -> None:
    app.command("export")(export)
    app.command("import")(import_)
