"""Reports from the tracked runs: ``prsa table``, ``prsa cost`` and ``prsa claims``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors, make_console, print_json


# =========================================================================== table
@friendly_errors
def table(
    which: Annotated[
        str,
        typer.Argument(help="Paper table number (3, 4, 10, 11), 'robustness', or an experiment name."),
    ],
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
    and LaTeX files ('robustness': per method, sensor level and world, with each level's
    change from none; Markdown and CSV). Below it, the failures by kind (time-out, give-up, collision,
    oscillation) per row, also written as <name>-failures.md and .csv.
    """
    from prsa_cli.reporting import robustness
    from prsa_cli.reporting.failures import failures_rich, make_failures
    from prsa_cli.reporting.tables import Table, make_table

    result: Table | robustness.RobustnessTable  # robustness: its own rows (method × level × world)
    if which == robustness.EXPERIMENT:
        result, written = robustness.make_robustness_table(spec_file=spec, out_dir=out)
    else:
        result, written = make_table(which, spec_file=spec, out_dir=out)
    rows, title, failure_files = make_failures(which, spec_file=spec, out_dir=out)
    if json_:
        print_json(
            {
                **result.as_json(),
                "files": [str(p) for p in written],
                "failures": [r.as_json() for r in rows],
                "failure_files": [str(p) for p in failure_files],
            }
        )
        return
    console = make_console()
    console.print(result.to_rich())
    console.print(failures_rich(rows, title))
    for path in [*written, *failure_files]:
        console.print(f"wrote {path}", highlight=False)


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
    make_console().print(view)
    if out is not None:
        make_console().print(f"wrote {out}", highlight=False)


# =========================================================================== claims
@friendly_errors
def claims(
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Also write the claims as Markdown here.")
    ] = None,
    json_: Annotated[bool, typer.Option("--json", help="Print JSON instead of a summary.")] = False,
    skip_absent: Annotated[
        bool,
        typer.Option(
            "--skip-absent",
            help="Leave out the claims whose MLflow experiment has no runs at all (default: pending).",
        ),
    ] = False,
) -> None:
    """Check the paper's claims against the tracked runs: each comparison with its 95 % interval
    (hierarchical bootstrap over seeds and tasks, Holm-corrected within a claim), and a verdict
    (reproduced, refuted, inconclusive, or pending while runs are missing) by one rule for all
    claims (see prsa_cli/reporting/verdicts.py)."""
    from prsa_cli.reporting.claims import check_claims, claims_markdown
    from prsa_cli.tracking.store import Store

    results = check_claims(Store.open(create=False), skip_absent=skip_absent)
    if out is not None:
        from prsa_cli.fileio import atomic_write

        atomic_write(out, claims_markdown(results))
    if json_:
        print_json([r.as_json() for r in results])
        return
    console = make_console()
    for r in results:
        console.print(f"{r.claim.key}: [bold]{r.verdict}[/]" + (f" ({r.magnitude})" if r.magnitude else ""))
        if r.provenance is not None:
            console.print(f"  {r.provenance.text()}", highlight=False, style="dim")
    if out is not None:
        console.print(f"wrote {out}", highlight=False)
