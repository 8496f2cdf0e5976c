"""``prsa policies``: the trained policies shipped with prsa."""

from __future__ import annotations

from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors, print_json

app = typer.Typer(
    help="Trained policies shipped with prsa: list them, add one from a training run.", no_args_is_help=True
)


@app.command("list")
@friendly_errors
def list_(
    json_: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
) -> None:
    """The shipped policies: what each was trained with and the SR measured when it was added.

    Evaluate one with prsa eval --model NAME; export it for a robot with prsa export-policy NAME.
    """
    from prsa_cli.policies import catalog

    entries = catalog()
    if json_:
        print_json([e.as_json() for e in entries])
        return
    from rich.console import Console
    from rich.table import Table

    from prsa_cli.policies import shipped_dir

    view = Table(title=f"shipped policies ({shipped_dir()})")
    for col in ("name", "algorithm", "state", "reward", "trained on", "budget", "from", "SR measured"):
        view.add_column(col)
    for e in entries:
        sr = ", ".join(f"{env} {100 * v:.0f}%" for env, v in e.measured_sr.items())
        view.add_row(
            e.name,
            e.algorithm,
            e.observation,
            e.reward,
            e.world,
            f"{e.total_steps:,} steps",
            f"{e.experiment}/{e.configuration} seed {e.seed}",
            sr,
        )
    Console().print(view)
    if not entries:
        Console().print("no policy is shipped yet: add one with prsa policies add --run ID --name NAME")


@app.command("add")
@friendly_errors
def add(
    run: Annotated[
        str, typer.Option("--run", "-r", help="The finished training run whose final policy to ship.")
    ],
    name: Annotated[
        str, typer.Option("--name", "-n", help="Its name in the catalog (lower case, digits, . _ -).")
    ],
    description: Annotated[str, typer.Option("--description", "-d", help="One line for the catalog.")] = "",
) -> None:
    """(For maintainers.) Write a training run's final policy into prsa_cli/policies/shipped/ and
    its catalog entry, measuring its SR on the fixed tasks of train and of its evaluation envs."""
    from prsa_cli.policies import add_policy

    entry = add_policy(run, name, description)
    sr = ", ".join(f"{env} {100 * v:.0f}%" for env, v in entry.measured_sr.items())
    typer.echo(f"added {entry.name} ({entry.file}): SR {sr}")
