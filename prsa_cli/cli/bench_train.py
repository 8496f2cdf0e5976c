"""``prsa bench train``: training throughput of SAC, IRSAC, TD3 and SB3's SAC (the peer).

Registered on the ``prsa bench`` group by :mod:`prsa_cli.cli.bench`; torch, the env and
stable-baselines3 are imported only when the command runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer

from prsa_cli.cli.common import friendly_errors, int_list, print_json
from prsa_cli.errors import input_error

if TYPE_CHECKING:
    from prsa_cli.bench.train import TrainBenchResult


def register(bench_app: typer.Typer) -> None:
    """Add the ``train`` command to ``prsa bench``."""
    bench_app.command("train")(bench_train_command)


@friendly_errors
def bench_train_command(
    hidden: Annotated[
        str, typer.Option("--hidden", help="Hidden widths to compare (two layers each), e.g. 256,512.")
    ] = "256,512",
    steps: Annotated[
        int, typer.Option("--steps", "-n", min=10, help="Timed env steps (+1 update each) per round.")
    ] = 200,
    rounds: Annotated[
        int, typer.Option("--rounds", min=1, help="Alternating timed rounds per agent (median).")
    ] = 3,
    threads: Annotated[
        int, typer.Option("--threads", min=0, help="torch threads for all agents (0: torch default).")
    ] = 0,
    agents: Annotated[
        str, typer.Option("--agents", help="Comma-separated subset of sac,irsac,td3,itd3,sb3_sac.")
    ] = "sac,irsac,td3,itd3,sb3_sac",
    as_json: Annotated[
        bool, typer.Option("--json", help="Print JSON (steps_per_s, ratio_vs_sb3) instead of a table.")
    ] = False,
) -> None:
    """Env step + one gradient update per step, batch 256, on prsa/MaplessNav-v0 (PRSA, R1)."""
    from prsa_cli.bench.train import AGENTS, bench_train, sb3_available

    sizes = int_list(hidden, "--hidden", minimum=1, example="256,512")
    chosen = [a.strip() for a in agents.split(",") if a.strip()]
    bad = [a for a in chosen if a not in AGENTS]
    if bad or not chosen:
        raise input_error(None, "--agents", f"unknown agent(s) {bad}", f"choose from {','.join(AGENTS)}")
    if "sb3_sac" in chosen and not sb3_available():
        typer.echo(
            "note: stable-baselines3 is not installed (pip install 'prsa[bench]'); "
            "measuring without the SB3 peer.",
            err=True,
        )
        chosen.remove("sb3_sac")
    result = bench_train(
        sizes,
        steps=steps,
        rounds=rounds,
        threads=threads or None,
        agents=chosen,
        progress=lambda line: typer.echo(line, err=True),
    )
    if as_json:
        print_json({"benchmark": "train", **result.model_dump()})
    else:
        _print_table(result)


def _print_table(result: TrainBenchResult) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=(
            f"prsa bench train: {result.env}, batch {result.batch_size}, 1 update/step, "
            f"{result.rounds}×{result.steps} steps (steps/s: median round), {result.threads} thread(s)"
        )
    )
    columns = (
        "hidden",
        "agent",
        "steps/s",
        "rounds",
        "× SB3 SAC",
        "target",
        "GFLOP/update",
        "GFLOP/s",
        "floor steps/s",
        "max × SB3",
    )
    for column in columns:
        table.add_column(column, justify="right" if column != "agent" else "left")
    for row in result.results:
        ratio = "" if row.ratio_vs_sb3 is None else f"{row.ratio_vs_sb3:.2f}"
        target = ""
        if row.target_ratio is not None and row.ratio_vs_sb3 is not None:
            target = f"≥ {row.target_ratio:.1f} " + (
                "[green]met[/]" if row.ratio_vs_sb3 >= row.target_ratio else "[red]missed[/]"
            )
        table.add_row(
            f"{row.hidden}×2",
            row.agent,
            f"{row.steps_per_s:.1f}",
            "/".join(f"{x:.1f}" for x in row.rounds),
            ratio,
            target,
            f"{row.gflop_per_update:.3f}",
            f"{row.attained_gflop_s:.1f}",
            f"{row.floor_steps_per_s:.1f}",
            "" if row.max_ratio_vs_sb3 is None else f"{row.max_ratio_vs_sb3:.2f}",
        )
    console = Console()
    console.print(table)
    peaks = ", ".join(f"{h}: {g:.1f}" for h, g in result.matmul_peak_gflop_s.items())
    console.print(
        f"matmul peak (best of 256×k @ k×k, k ∈ {{h, 512}}; GFLOP/s) {peaks}. "
        "floor steps/s = peak / GFLOP per update: "
        "the rate if everything but the matmuls were free; max × SB3 = floor / SB3's steps/s."
    )
    console.print(
        f"load average (1 min) before/after: {result.load_average_1min_before:.2f} / "
        f"{result.load_average_1min_after:.2f} on {__import__('os').cpu_count()} cores"
    )
