"""Figure 2 of the paper: risk areas of PRSA, LN and Rec for an 8-beam LiDAR.

Panels (a)–(c) colour the plane around the robot by the threat that each state
representation assigns to an obstacle at that bearing and distance, with 8 evenly
spaced beams over the 190° field of view (each beam owns a 23.75° wedge; the value
is that of the beam's state entry). The values come from the env's own observation
strategies (k = 1, so nothing is pooled). Each state is mapped to a threat in [0, 1]
by a monotone map, so that dark means threatening in every panel, and scaled so that
its largest value outside the collision radius (l >= D_coll = 0.35 m) is 1:

* PRSA: the state value itself, h = sin(β·θ)·η^l (eq. 8), over its peak e^{-0.35};
* LN: 1 − l/L_max (eq. 2 with k = 1), over 1 − D_coll/L_max;
* Rec: 1/(l − j) with j = 0 (eq. 3), over 1/D_coll.

Panel (d) is a scenario with the 8 beams cast against a few obstacles, and panel (e)
the three threat vectors of that scenario side by side.

Only :func:`draw_figure2` imports matplotlib (the object API, no pyplot state).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from prsa_cli.env.metrics import D_COLL
from prsa_cli.env.observations import Observation, ScanSpec, beam_angles, make_observation
from prsa_cli.errors import input_error

N_BEAMS = 8
FOV_DEG = 190.0  # [deg]
SCAN = ScanSpec(n_beams=N_BEAMS, fov_deg=FOV_DEG, range_min=0.15, range_max=8.0)
PLOT_RADIUS = 4.0  # [m] shown around the robot; beyond it every map is nearly flat

# Scenario of panel (d), robot frame (x ahead, y left) [m]
CIRCLES: tuple[tuple[float, float, float], ...] = ((1.4, 0.25, 0.3), (2.8, 2.6, 0.45), (0.5, 1.9, 0.25))
WALL: tuple[tuple[float, float], tuple[float, float]] = ((-1.0, -0.9), (3.5, -0.9))

Array = NDArray[np.float64]


def _strategies() -> dict[str, Observation]:
    return {
        "PRSA": make_observation({"kind": "prsa", "k": 1}, SCAN),
        "LN": make_observation({"kind": "ln", "k": 1}, SCAN),
        "Rec": make_observation({"kind": "rec", "k": 1, "j": 0.0}, SCAN),
    }


def _raw_threat(name: str, strategy: Observation, ranges: Array) -> Array:
    z = strategy.observe(ranges, 1.0, 0.0, 0.0, 0.0)[: strategy.scan_size].astype(np.float64)
    return 1.0 - z if name == "LN" else z  # LN is small when close; PRSA and Rec are large


# the largest threat outside the collision radius: an obstacle at D_coll (straight ahead)
PEAK = {
    "PRSA": math.exp(-D_COLL),  # sin(90°)·η^{D_coll}, η = e^{-1}
    "LN": 1.0 - D_COLL / SCAN.range_max,
    "Rec": 1.0 / D_COLL,  # j = 0
}


def threat(name: str, strategy: Observation, ranges: Array) -> Array:
    """Threat in [0, 1] that ``strategy`` assigns to each beam of ``ranges`` [m] (see module doc)."""
    peak = PEAK[name]
    values: Array = np.clip(_raw_threat(name, strategy, np.maximum(ranges, D_COLL)) / peak, 0.0, 1.0)
    return values


def threat_map(name: str, strategy: Observation, radii: Array) -> Array:
    """(len(radii), 8) threat of an obstacle at each distance in each beam's wedge."""
    values: Array = np.stack([threat(name, strategy, np.full(N_BEAMS, r)) for r in radii])
    return values


def cast(angles: Array, range_max: float = SCAN.range_max) -> Array:
    """Ranges [m] of beams from the origin at ``angles`` [rad] against the scenario obstacles."""
    out = np.full(len(angles), range_max)
    for i, a in enumerate(angles):
        ux, uy = math.cos(a), math.sin(a)
        for cx, cy, rad in CIRCLES:
            b = ux * cx + uy * cy
            disc = b * b - (cx * cx + cy * cy - rad * rad)
            if disc >= 0.0 and b - math.sqrt(disc) > 0.0:
                out[i] = min(out[i], b - math.sqrt(disc))
        (ax, ay), (bx, by) = WALL
        ex, ey = bx - ax, by - ay
        den = ux * ey - uy * ex
        if abs(den) > 1e-12:
            t = (ax * ey - ay * ex) / den  # distance along the beam
            s = (ax * uy - ay * ux) / den  # position along the wall
            if t > 0.0 and 0.0 <= s <= 1.0:
                out[i] = min(out[i], t)
    clipped: Array = np.clip(out, SCAN.range_min, range_max)
    return clipped


def _to_plot(x: Array | float, y: Array | float) -> tuple[Any, Any]:
    """Robot frame (x ahead, y left) -> page (right, up): ahead points up."""
    return -np.asarray(y), np.asarray(x)


def draw_figure2(out: Path) -> Path:
    """Draw Figure 2 (risk maps of PRSA, LN, Rec and the 8-beam scenario) as a PNG at ``out``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise input_error(None, "--out", f"'{out}' is not a .png file", "give a file name ending in .png")
    strategies = _strategies()
    fov = math.radians(FOV_DEG)
    edges = -fov / 2 + np.arange(N_BEAMS + 1) * fov / N_BEAMS  # wedge boundaries [rad]

    fig = Figure(figsize=(13.5, 8.0), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 6)
    _draw_risk_maps(fig, grid, strategies, edges)
    ranges = cast(beam_angles(N_BEAMS, fov))
    _draw_scenario(fig.add_subplot(grid[1, 0:3]), strategies, edges, ranges)
    _draw_threat_bars(fig.add_subplot(grid[1, 3:6]), strategies, ranges)
    fig.suptitle(
        "Risk areas of LiDAR state representations (paper Fig. 2): PRSA weighs distance by bearing, "
        "LN and Rec by distance only",
        fontsize=11,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, bbox_inches="tight", pad_inches=0.2)
    return out


def _draw_risk_maps(fig: Any, grid: Any, strategies: dict[str, Any], edges: Array) -> None:
    """Panels (a)-(c): each strategy's threat over bearing and distance, as polar maps."""
    from matplotlib.projections.polar import PolarAxes

    fov = math.radians(FOV_DEG)
    radii = np.linspace(D_COLL, PLOT_RADIUS, 161)
    centres = 0.5 * (radii[1:] + radii[:-1])
    mesh = None
    polar_axes = []
    for col, (name, strategy) in enumerate(strategies.items()):
        polar = fig.add_subplot(grid[0, 2 * col : 2 * col + 2], projection="polar")
        assert isinstance(polar, PolarAxes)
        values = threat_map(name, strategy, centres)
        mesh = polar.pcolormesh(edges, radii, values, cmap="Greys", vmin=0.0, vmax=1.0, shading="flat")
        polar_axes.append(polar)
        polar.set_theta_zero_location("N")  # ahead is up; positive bearings (left) to the left
        polar.set_thetamin(-FOV_DEG / 2)
        polar.set_thetamax(FOV_DEG / 2)
        polar.set_rlim(0.0, PLOT_RADIUS)
        polar.fill_between(np.linspace(-fov / 2, fov / 2, 50), 0.0, 0.3, color="tab:blue")  # the robot
        polar.set_rticks([1, 2, 3, 4])
        polar.set_xticks(np.radians([-90, -45, 0, 45, 90]))
        polar.tick_params(labelsize=8)
        polar.set_title(f"({'abc'[col]}) {name}", fontsize=11)
    assert mesh is not None
    fig.colorbar(mesh, ax=polar_axes, location="right", shrink=0.45, label="relative threat (dark = high)")


def _draw_scenario(ax: Any, strategies: dict[str, Any], edges: Array, ranges: Array) -> None:
    """Panel (d): the 8-beam scenario, each beam drawn as thick as PRSA rates its threat."""
    from matplotlib.patches import Circle, Polygon, Wedge

    angles = beam_angles(N_BEAMS, math.radians(FOV_DEG))
    ax.set_aspect("equal")
    ax.set_title("(d) scenario: 8 evenly spaced beams", fontsize=11)
    for i in range(N_BEAMS):
        start, end = 90.0 + math.degrees(edges[i]), 90.0 + math.degrees(edges[i + 1])
        ax.add_patch(Wedge((0.0, 0.0), PLOT_RADIUS, start, end, facecolor="none", edgecolor="0.85", lw=0.6))
    prsa = threat("PRSA", strategies["PRSA"], ranges)
    for i, (a, r) in enumerate(zip(angles, ranges, strict=True)):
        px, py = _to_plot(r * math.cos(a), r * math.sin(a))
        ax.plot([0.0, px], [0.0, py], color="tab:red", lw=0.8 + 3.0 * prsa[i], alpha=0.8)
        ax.plot(px, py, "o", color="tab:red", ms=4)
        rl = min(r + 0.25, PLOT_RADIUS - 0.3)
        lx, ly = _to_plot(rl * math.cos(a), rl * math.sin(a))
        ax.annotate(str(i + 1), (float(lx), float(ly)), fontsize=8, ha="center", va="center")
    for cx, cy, rad in CIRCLES:
        px, py = _to_plot(cx, cy)
        ax.add_patch(Circle((float(px), float(py)), rad, color="0.35"))
    (ax_, ay_), (bx_, by_) = WALL
    p0, p1 = _to_plot(ax_, ay_), _to_plot(bx_, by_)
    ax.plot([p0[0], p1[0]], [p0[1], p1[1]], color="0.2", lw=3)
    ax.add_patch(Circle((0.0, 0.0), 0.3, facecolor="tab:blue", edgecolor="k"))
    ax.add_patch(Polygon([(-0.12, 0.05), (0.12, 0.05), (0.0, 0.3)], color="white"))
    ax.set_xlim(-PLOT_RADIUS, PLOT_RADIUS)
    ax.set_ylim(-1.2, PLOT_RADIUS)
    ax.set_xlabel("lateral [m] (left < 0 < right)")
    ax.set_ylabel("ahead [m]")


def _draw_threat_bars(ax: Any, strategies: dict[str, Any], ranges: Array) -> None:
    """Panel (e): the threat each strategy gives each beam of the scenario."""
    ax.set_title("(e) threat per beam in (d)", fontsize=11)
    x = np.arange(1, N_BEAMS + 1)
    width = 0.27
    for k, (name, strategy) in enumerate(strategies.items()):
        ax.bar(x + (k - 1) * width, threat(name, strategy, ranges), width, label=name)
    ax.set_xticks(x, [f"{i}\n{r:.2f} m" for i, r in zip(x, ranges, strict=True)], fontsize=8)
    ax.set_xlabel("beam (1 = rightmost) and its range")
    ax.set_ylabel("relative threat in [0, 1]")
    ax.set_ylim(0.0, 1.0)
    ax.legend(fontsize=9)
