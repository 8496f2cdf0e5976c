"""``prsa bench planners``: decision time per step of APF and MoveBase.

Registered on the ``prsa bench`` group by :mod:`prsa_cli.cli.bench`; the planners,
the env and numba are imported only when the command runs.
"""

from __future__ import annotations

from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors, print_json

DWA_TARGET_MS = 5.0  # [ms] median DWA step: the robot runs at 10 Hz


def register(bench_app: typer.Typer) -> None:
    """Add the ``planners`` command to ``prsa bench``."""
    bench_app.command("planners")(bench_planners_command)


@friendly_errors
def bench_planners_command(
    world: Annotated[str, typer.Option("--world", help="World whose evaluation tasks are driven.")] = "senv2",
    episodes: Annotated[
        int, typer.Option("--episodes", "-n", min=1, help="Evaluation tasks per planner.")
    ] = 5,
    max_steps: Annotated[
        int, typer.Option("--max-steps", min=10, help="T_max of each episode [steps].")
    ] = 500,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the task list.")] = 0,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object instead of a table.")
    ] = False,
) -> None:
    """Median and p99 decision time per step: APF, and MoveBase with its global replan and DWA apart."""
    import os

    from prsa_cli.bench.planners import bench_planners

    result = bench_planners(world=world, episodes=episodes, max_episode_steps=max_steps, seed=seed)
    load = os.getloadavg()[0]
    if as_json:
        print_json(
            {
                "benchmark": "planners",
                "cpu_count": os.cpu_count(),
                "load_average_1min": load,
                **result.model_dump(),
            }
        )
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"prsa bench planners: {result.episodes} evaluation tasks of {result.world}")
    for column, justify in (("planner", "left"), ("part", "left"), ("steps", "right")):
        table.add_column(column, justify=justify)  # type: ignore[arg-type]
    table.add_column("median (ms)", justify="right")
    table.add_column("p99 (ms)", justify="right")
    rows = (
        ("APF", "decision (act)", result.apf_decision),
        ("MoveBase", "decision (act)", result.movebase_decision),
        ("MoveBase", "global replan", result.movebase_global_replan),
        ("MoveBase", "local costmap", result.movebase_local_costmap),
        ("MoveBase", f"DWA ({result.dwa_samples} samples)", result.movebase_dwa),
        ("MoveBase", "local step (costmap + DWA)", result.movebase_local_step),
    )
    for planner, part, t in rows:
        table.add_row(planner, part, str(t.count), f"{t.median_ms:.3f}", f"{t.p99_ms:.3f}")
    console = Console()
    console.print(table)
    console.print(
        f"outcomes: APF {result.apf_outcomes}, MoveBase {result.movebase_outcomes}; "
        f"load average (1 min): {load:.2f} on {os.cpu_count()} cores; "
        f"target: DWA step <= {DWA_TARGET_MS:g} ms median",
        highlight=False,
    )
