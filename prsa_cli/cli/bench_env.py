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
    repeats: Annotated[int, typer.Option("--repeats", min=1, help="Runs per case; the fastest is kept.")] = 3,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the tasks and the random actions.")] = 0,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print JSON (with step_per_s) instead of a table.")
    ] = False,
) -> None:
    """Steps/s of env.step: prsa + r1 in senv2 and denv0, raw + r3 for comparison."""
    import os

    from prsa_cli.bench.env import bench_env

    results = bench_env(steps=steps, repeats=repeats, seed=seed)
    if as_json:
        print_json(
            {
                "benchmark": "env",
                "steps": steps,
                "repeats": repeats,
                "seed": seed,
                "cpu_count": os.cpu_count(),
                "load_average_1min": os.getloadavg()[0],
                "results": [r.model_dump() for r in results],
            }
        )
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"prsa bench env: {steps} random-action steps per case, best of {repeats}")
    table.add_column("case")
    for column in ("episodes", "step/s", "CPU step/s", "sim CPU step/s", "env CPU µs"):
        table.add_column(column, justify="right")
    for r in results:
        table.add_row(
            f"{r.world}/{r.observation}/{r.reward}",
            str(r.episodes),
            f"{r.step_per_s:,.0f}",
            f"{r.cpu_step_per_s:,.0f}",
            f"{r.sim_cpu_step_per_s:,.0f}",
            f"{r.env_overhead_us:.1f}",
        )
    console = Console()
    console.print(table)
    console.print(
        f"step/s: env.step per wall-clock second; CPU: per second of this process's CPU time; env CPU µs: "
        f"per step outside Simulator.step. Load average (1 min) {os.getloadavg()[0]:.2f} on "
        f"{os.cpu_count()} cores. Target: >= 15,000 step/s for senv2/prsa/r1.",
        highlight=False,
    )
