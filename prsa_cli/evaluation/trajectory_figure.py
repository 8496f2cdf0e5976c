"""Drawing evaluated episodes: a world's obstacles and the robot's paths, coloured by outcome.

``prsa eval`` logs one such figure per scenario (``figures/<env>.png``); the paper's
trajectory figures (Figs. 8 and 12, :mod:`prsa_cli.reporting.trajectory_figures`) draw
their panels with the same functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.fileio import atomic_write

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from prsa_cli.simulator.geometry import WorldSpec

OUTCOME_COLORS = {"success": "tab:blue", "collision": "tab:red", "lost": "tab:purple"}
FIGURE_DPI = 130  # [dots per inch] of every PNG prsa writes


def pyplot() -> Any:
    """matplotlib's pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


NOTE_KEY = "Description"  # the PNG text chunk holding a figure's note (its provenance)
NOTE_WIDTH = 170  # [characters] per line of the note under a figure


def save_png(fig: Any, out: Path, note: str | None = None) -> Path:
    """Write ``fig`` as a PNG (creating the folder) and close it; ``note`` goes under the
    figure in small print and into the PNG's ``Description`` text chunk."""
    import textwrap

    out.parent.mkdir(parents=True, exist_ok=True)
    if note:
        fig.text(0.0, 0.0, textwrap.fill(note, NOTE_WIDTH), fontsize=5, color="0.35", ha="left", va="top")
    fig.savefig(out, dpi=FIGURE_DPI, bbox_inches="tight", metadata={NOTE_KEY: note} if note else None)
    pyplot().close(fig)
    return out


def figure_note(path: Path) -> str | None:
    """The note :func:`save_png` wrote into a PNG, or None."""
    from PIL import Image

    with Image.open(path) as image:
        text = getattr(image, "text", {}).get(NOTE_KEY)
    return str(text) if text else None


def save_figure(
    fig: Any,
    out: Path,
    rows: Sequence[dict[str, Any]] | None = None,
    suffix: str = "",
    note: str | None = None,
) -> Path:
    """Write the PNG (with ``note``), and ``rows`` -- the numbers it plots -- as
    ``<out stem><suffix>.csv`` beside it."""
    save_png(fig, out, note)
    if rows is not None:
        write_rows(out.with_name(f"{out.stem}{suffix}.csv"), rows)
    return out


def write_rows(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """``rows`` as CSV (columns in first-seen order; floats as Python writes them)."""
    import csv
    import io

    columns: list[str] = list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, buffer.getvalue())
    return path


def draw_world(ax: Axes, world: WorldSpec) -> None:
    """Static obstacles and walls of ``world`` as matplotlib patches."""
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Polygon as PolygonPatch

    from prsa_cli.simulator.geometry import Circle, Segment, shape_vertices

    for shape in world.static_shapes():
        if isinstance(shape, Circle):
            ax.add_patch(CirclePatch(shape.center, shape.radius, color="0.45"))
        elif isinstance(shape, Segment):
            ax.plot([shape.a[0], shape.b[0]], [shape.a[1], shape.b[1]], color="0.1", lw=1.5)
        else:
            ax.add_patch(PolygonPatch(list(shape_vertices(shape)), closed=True, color="0.45"))
    for obstacle in world.dynamic:
        c = obstacle.shape.center
        ax.plot([c[0]], [c[1]], marker="s", color="tab:orange", ms=5)
    x0, y0, x1, y1 = world.bounds
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.set_aspect("equal")


def draw_trajectories(
    ax: Axes, world: WorldSpec, episodes: Sequence[dict[str, Any]], max_episodes: int
) -> None:
    draw_world(ax, world)
    colors = OUTCOME_COLORS
    for ep in [e for e in episodes if e.get("repeat", 0) == 0][:max_episodes]:
        xy = np.asarray(ep["xy"], dtype=np.float64)
        if xy.size == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], color=colors.get(ep["outcome"], "k"), lw=0.8, alpha=0.8)
        ax.plot([ep["goal"][0]], [ep["goal"][1]], marker="*", color="tab:green", ms=6)
        if ep["outcome"] == "collision":
            ax.plot([xy[-1, 0]], [xy[-1, 1]], marker="x", color="tab:red", ms=7, mew=2)
        elif ep["outcome"] == "lost":
            ax.plot([xy[-1, 0]], [xy[-1, 1]], marker="^", color="tab:purple", ms=6)


def draw_eval_trajectories(
    out: Path, world: WorldSpec, episodes: Sequence[dict[str, Any]], title: str
) -> Path:
    """One evaluation's trajectories (logged by ``prsa eval`` as ``figures/<env>.png``)."""
    fig, ax = pyplot().subplots(figsize=(5, 5))
    draw_trajectories(ax, world, episodes, max_episodes=len(episodes))
    ax.set_title(title, fontsize=8)
    return save_png(fig, out)
