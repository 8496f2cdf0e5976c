"""``prsa worlds``: list, draw and check worlds (built-in, TOML world files, ROS maps).

Only typer and the standard library are imported at module level; the simulator
(pymunk, numba, Pillow) is imported inside the commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from prsa_cli.cli.common import friendly_errors, print_json
from prsa_cli.errors import input_error

app = typer.Typer(
    help="The paper's worlds and user worlds: list them, draw them, check them.",
    no_args_is_help=True,
)

WorldArg = Annotated[
    str,
    typer.Argument(
        help="Built-in world name (train, senv0..senv3, denv0), a .toml world file or a ROS map .yaml."
    ),
]


def _summary(world: Any) -> dict[str, Any]:
    from prsa_cli.simulator.simulator import static_arrays

    return {
        "name": world.name,
        "size_m": [round(world.width, 6), round(world.height, 6)],
        "bounds": list(world.bounds),
        "walls": world.walls,
        "obstacles": len(world.obstacles),
        "edges": static_arrays(world).n_edges,
        "dynamic": len(world.dynamic),
        "fixed_tasks": len(world.tasks),
        "source": world.source,
        "description": world.description,
    }


@app.command("list")
@friendly_errors
def list_worlds(
    json_out: Annotated[
        bool, typer.Option("--json", help="Print one JSON document instead of a table.")
    ] = False,
    extra: Annotated[
        list[str] | None,
        typer.Option("--map", "--world", help="Also list this world file or ROS map (repeatable)."),
    ] = None,
) -> None:
    """List the built-in worlds (and any given files): size, obstacle and dynamic-obstacle counts."""
    from prsa_cli.simulator.catalog import builtin_world_names, load_world

    worlds = [load_world(n) for n in builtin_world_names()] + [load_world(p) for p in (extra or [])]
    rows = [_summary(w) for w in worlds]
    if json_out:
        print_json({"worlds": rows})
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="prsa worlds")
    for col, kw in [
        ("name", {"style": "bold"}),
        ("size [m]", {"justify": "right"}),
        ("walls", {}),
        ("obstacles", {"justify": "right"}),
        ("dynamic", {"justify": "right"}),
        ("description", {"overflow": "fold"}),
    ]:
        table.add_column(col, **kw)  # type: ignore[arg-type]
    for r in rows:
        w, h = r["size_m"]
        table.add_row(
            r["name"],
            f"{w:g} x {h:g}",
            "yes" if r["walls"] else "no",
            str(r["obstacles"]),
            str(r["dynamic"]),
            r["description"],
        )
    Console().print(table)


@app.command("show")
@friendly_errors
def show(
    world: WorldArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG file to write.")],
    tasks: Annotated[int, typer.Option("--tasks", min=0, help="Draw the first N evaluation tasks.")] = 10,
    scale: Annotated[
        float | None, typer.Option("--scale", min=1.0, help="Pixels per metre (default: about 800 px).")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the world's summary as JSON.")] = False,
) -> None:
    """Draw a world or a map to a PNG: obstacles, dynamic obstacles and their lanes, regions, tasks."""
    if out.suffix.lower() != ".png":
        raise input_error(None, "--out", f"'{out}' is not a .png file", "give a path ending in .png")
    from prsa_cli.simulator.catalog import load_world
    from prsa_cli.simulator.render import render, save_png
    from prsa_cli.simulator.tasks import evaluation_tasks

    spec = load_world(world)
    task_list = evaluation_tasks(spec, tasks) if tasks else []
    img = render(spec, tasks=task_list, show_regions=True, show_paths=True, px_per_m=scale)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_png(img, str(out))
    if json_out:
        print_json({**_summary(spec), "out": str(out), "image_px": [img.shape[1], img.shape[0]]})
    else:
        typer.echo(
            f"wrote {out} ({img.shape[1]}x{img.shape[0]} px): {spec.name}, {len(spec.obstacles)} obstacles, "
            f"{len(spec.dynamic)} dynamic, {len(task_list)} tasks drawn"
        )


@app.command("check")
@friendly_errors
def check(
    world: WorldArg,
    tasks: Annotated[int, typer.Option("--tasks", min=1, help="Evaluation tasks to draw as a check.")] = 100,
    json_out: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """Validate a world: load it, build the simulator, and draw reachable evaluation tasks."""
    import numpy as np

    from prsa_cli.simulator.catalog import load_world
    from prsa_cli.simulator.simulator import Simulator
    from prsa_cli.simulator.tasks import PATH_CLEARANCE, evaluation_tasks, reachability

    spec = load_world(world)
    reach = reachability(spec)
    task_list = evaluation_tasks(spec, tasks)
    sim = Simulator(spec)
    sim.reset(task_list[0].start, np.random.default_rng(0))
    report = {
        **_summary(spec),
        "grid_cells": [reach.grid.rows, reach.grid.cols],
        "free_fraction": round(float(reach.path_free.mean()), 4),
        "free_components": int(reach.labels.max()),
        "path_clearance_m": PATH_CLEARANCE,
        "tasks": len(task_list),
        "first_start_clearance_m": round(sim.nearest_distance, 4),
    }
    if json_out:
        print_json(report)
        return
    typer.echo(
        f"ok: {spec.name} ({spec.width:g} x {spec.height:g} m), {report['obstacles']} obstacles "
        f"({report['edges']} edges), {report['dynamic']} dynamic, free {100 * report['free_fraction']:.1f}% "
        f"in {report['free_components']} component(s) at {PATH_CLEARANCE:g} m clearance, "
        f"{len(task_list)} reachable tasks"
    )
