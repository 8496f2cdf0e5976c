"""``prsa bench onnx``: per-action latency of an exported policy at batch 1."""

from __future__ import annotations

from typing import Annotated

import typer

from prsa_cli.cli.common import friendly_errors, print_json


def register(bench_app: typer.Typer) -> None:
    """Add the ``onnx`` command to ``prsa bench``."""
    bench_app.command("onnx")(bench_onnx_command)


@friendly_errors
def bench_onnx_command(
    policy: Annotated[str, typer.Argument(help="A shipped policy name or a .safetensors policy file.")],
    observations: Annotated[
        int, typer.Option("--observations", "-n", min=10, help="Recorded observations.")
    ] = 500,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object instead of a table.")
    ] = False,
) -> None:
    """Median and p99 latency per action at batch 1: ONNX Runtime, the torch actor, and the
    scan → observation step of the robot runtime (one thread each)."""
    from prsa_cli.bench.onnx import bench_onnx

    result = bench_onnx(policy, observations)
    if as_json:
        print_json(result.model_dump())
        return
    from rich.console import Console
    from rich.table import Table

    view = Table(title=f"latency per call at batch 1, {result.policy} (obs {result.obs_dim})")
    for col in ("path", "median (µs)", "p99 (µs)", "calls"):
        view.add_column(col, justify="left" if col == "path" else "right")
    for name, lat in (
        ("ONNX Runtime", result.onnx),
        ("torch actor", result.torch),
        ("scan → observation", result.observation),
    ):
        view.add_row(name, f"{lat.median_us:.1f}", f"{lat.p99_us:.1f}", str(lat.calls))
    Console().print(view)
