"""``prsa bench shield``: the safety shield's cost per control step."""

from __future__ import annotations

from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors, print_json

TARGET_MS = 0.2  # [ms] per step: the shield's budget inside a 100 ms control step


def register(bench_app: typer.Typer) -> None:
    """Add the ``shield`` command to ``prsa bench``."""
    bench_app.command("shield")(bench_shield_command)


@friendly_errors
def bench_shield_command(
    world: Annotated[
        str, typer.Option("--world", help="World the scans are recorded in (denv0: moving obstacles).")
    ] = "denv0",
    steps: Annotated[int, typer.Option("--steps", "-n", min=10, help="Recorded control steps.")] = 2000,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object instead of a table.")
    ] = False,
) -> None:
    """Median and p99 time of one shield decision, when the command passes and when it is replaced."""
    from prsa_cli.bench.shield import bench_shield

    result = bench_shield(world, steps)
    if as_json:
        print_json({**result.model_dump(), "target_ms": TARGET_MS})
        return
    typer.echo(
        f"shield on {result.world}, {result.steps} steps, {100 * result.intervened_share:.1f} % replaced: "
        f"pass median {result.pass_median_us:.0f} µs (p99 {result.pass_p99_us:.0f}), replace median "
        f"{result.replace_median_us:.0f} µs (p99 {result.replace_p99_us:.0f}); all steps median "
        f"{result.all_median_us:.0f} µs (target {TARGET_MS * 1000:.0f} µs); moving points tracked on "
        f"{100 * result.moving_share:.1f} % of the steps; the numpy reference on the same steps: median "
        f"{result.reference_median_us:.0f} µs ({result.speedup:.1f}x slower)"
    )
