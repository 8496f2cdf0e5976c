"""``prsa figure N --out FILE``: draw one of the paper's figures as a PNG.

Figure 2 (risk maps of PRSA, LN and Rec) needs no runs; the others are built only
from tracked MLflow runs. Each figure is a function ``draw(out: Path, **options)``
in the module named below, imported only when asked for.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors
from prsa_cli.errors import input_error

# figure number -> (module, function)
FIGURES: dict[int, tuple[str, str]] = {
    2: ("prsa_cli.env.risk_figure", "draw_figure2"),
    7: ("prsa_cli.reporting.figures", "draw_figure7"),
    8: ("prsa_cli.reporting.trajectory_figures", "draw_figure8"),
    9: ("prsa_cli.reporting.figures", "draw_figure9"),
    10: ("prsa_cli.reporting.figures", "draw_figure10"),
    11: ("prsa_cli.reporting.figures", "draw_figure11"),
    12: ("prsa_cli.reporting.trajectory_figures", "draw_figure12"),
}
# figures beyond the paper, by name
NAMED_FIGURES: dict[str, tuple[str, str]] = {
    "robustness": ("prsa_cli.reporting.robustness", "draw_robustness"),  # SR against sensor level
}


@friendly_errors
def figure(
    number: Annotated[
        str, typer.Argument(help="Paper figure number (2, 7, 8, 9, 10, 11 or 12), or 'robustness'.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output PNG file.")] = Path("figure.png"),
    exp: Annotated[
        str | None,
        typer.Option("--exp", help="Draw from this experiment's runs instead of the figure's default."),
    ] = None,
) -> None:
    """Draw one of the paper's figures (or a named one: robustness) to a PNG file."""
    known = {**{str(k): v for k, v in FIGURES.items()}, **NAMED_FIGURES}
    if number not in known:
        choices = [*map(str, sorted(FIGURES)), *NAMED_FIGURES]
        raise input_error(None, "NUMBER", f"figure {number} is not available", f"choose one of {choices}")
    module_name, func_name = known[number]
    module = importlib.import_module(module_name)
    draw = getattr(module, func_name)
    if exp is not None and number == "2":
        raise input_error(
            None, "--exp", "figure 2 is drawn from the paper's example, not from runs", "drop --exp"
        )
    written = Path(draw(out) if exp is None else draw(out, which=exp) or out)
    typer.echo(f"wrote {written}")
    from prsa_cli.evaluation.trajectory_figure import figure_note

    note = figure_note(written) if written.suffix.lower() == ".png" and written.is_file() else None
    if note:  # the commits of the runs behind the figure (figure 2 has none)
        typer.echo(note)
