"""``prsa bench env``: env.step throughput with the paper's observation and reward.

Registered on the ``prsa bench`` group by :mod:`prsa_cli.cli.bench`; the simulator
and the env are imported only when the command runs.
"""

from __future__ import annotations

from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors, print_json


def register(bench_app: typer.Typer) -> None:
    """Add the ``env`` command to ``prsa bench``."""
    bench_app.command("env")(bench_env_command)


@friendly_errors
def bench_env_command(
    steps: Annotated[int, typer.Option("--steps", "-n", min=100, help="Timed env steps per case.")] = 20_000,
    seed: Annotated[
        int, typer.Option("--seed", help="Seed of the worlds' tasks and the random actions.")
    ] = 0,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print JSON (with step_per_s) instead of a table.")
    ] = False,
) -> None:
    """Steps/s of env.step: prsa + r1 in senv2 and denv0, raw + r3 for comparison."""
    import os

    from prsa_cli.bench.env import bench_env

    results = bench_env(steps=steps, seed=seed)
    if as_json:
        print_json(
            {
                "benchmark": "env",
                "steps": steps,
                "seed": seed,
                "cpu_count": os.cpu_count(),
                "load_average_1min": os.getloadavg()[0],
                "results": [r.model_dump() for r in results],
            }
        )
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"prsa bench env: {steps} random-action steps per case, one process")
    for column in (
        "world",
        "observation",
        "reward",
        "episodes",
        "env.step/s",
        "µs/step",
        "sim.step/s",
        "env µs/step",
    ):
        table.add_column(column, justify="right" if column[0] in "e µs" and column != "world" else "left")
    for r in results:
        table.add_row(
            r.world,
            r.observation,
            r.reward,
            str(r.episodes),
            f"{r.step_per_s:,.0f}",
            f"{r.us_per_step:.1f}",
            f"{r.sim_step_per_s:,.0f}",
            f"{r.env_overhead_us:.1f}",
        )
    console = Console()
    console.print(table)
    console.print(
        f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; target >= 15,000 step/s "
        "for prsa + r1 in senv2",
        highlight=False,
    )
