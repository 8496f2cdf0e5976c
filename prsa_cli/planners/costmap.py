"""2-D costmaps in the style of ROS ``costmap_2d``.

A costmap is a grid of ``uint8`` costs over the plane:

* ``LETHAL_OBSTACLE`` (254): the cell holds an obstacle;
* ``INSCRIBED_INFLATED_OBSTACLE`` (253): an obstacle lies within the inscribed
  radius of the cell centre, so the robot centred there collides;
* ``252 * exp(-cost_scaling_factor * (d - inscribed_radius))`` for an obstacle at
  distance ``d`` in (inscribed_radius, inflation_radius] (the inflation layer);
* ``FREE_SPACE`` (0) beyond the inflation radius.

Distances are Euclidean between cell centres, as in ``costmap_2d``'s inflation
layer, computed with an exact two-pass distance transform (Meijster et al. 2000,
with the lower-envelope step of Felzenszwalb and Huttenlocher 2012). Grids are
indexed ``[row, col]`` with rows along +y and columns along +x; ``origin`` is the
world position of the lower-left corner of cell (0, 0), as in a ROS map and
``prsa_cli.simulator.occupancy``.

Two layers feed the costmaps of :mod:`prsa_cli.planners.movebase`: the static map
(rasterised from the world geometry: MoveBase is given the map) and an
:class:`ObstacleLayer` that marks LiDAR returns and clears the cells that beams
pass through, so moving obstacles are seen only through the LiDAR.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

FREE_SPACE = 0  # [-] cost of a cell far from any obstacle
MAX_INFLATED_COST = 252  # [-] cost just outside the inscribed radius
INSCRIBED_INFLATED_OBSTACLE = 253  # [-] robot centre here collides
LETHAL_OBSTACLE = 254  # [-] obstacle cell
_FAR = 1e18  # [cells^2] squared distance that stands for "no obstacle"
_TOL = 1e-9  # [m] tolerance of the radius comparisons (7 * 0.05 is 0.35000000000000003)


@dataclass(frozen=True)
class GridGeometry:
    """Where a grid lies in the world."""

    resolution: float  # [m/cell]
    origin: tuple[float, float]  # [m] lower-left corner of cell (0, 0)
    shape: tuple[int, int]  # (rows, cols)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding world point (x, y) [m]; may lie outside the grid."""
        return (
            math.floor((y - self.origin[1]) / self.resolution),
            math.floor((x - self.origin[0]) / self.resolution),
        )

    def contains(self, row: int, col: int) -> bool:
        return 0 <= row < self.shape[0] and 0 <= col < self.shape[1]

    def center_of(self, row: int, col: int) -> tuple[float, float]:
        """World position [m] of the centre of cell (row, col)."""
        return (
            self.origin[0] + (col + 0.5) * self.resolution,
            self.origin[1] + (row + 0.5) * self.resolution,
        )

    def centers(self, cells: np.ndarray) -> np.ndarray:
        """World positions (n, 2) [m] of the centres of cells given as (n, 2) (row, col)."""
        xs = self.origin[0] + (cells[:, 1] + 0.5) * self.resolution
        ys = self.origin[1] + (cells[:, 0] + 0.5) * self.resolution
        return np.column_stack((xs, ys))


@dataclass(frozen=True)
class Costmap:
    """Costs and obstacle distances on one grid."""

    geometry: GridGeometry
    cost: np.ndarray  # (rows, cols) uint8
    distance: np.ndarray  # (rows, cols) float64 [m] from the cell centre to the nearest obstacle cell centre

    def cost_at(self, x: float, y: float) -> int:
        """Cost of the cell under world point (x, y) [m]; off the grid counts as lethal."""
        row, col = self.geometry.cell_of(x, y)
        if not self.geometry.contains(row, col):
            return LETHAL_OBSTACLE
        return int(self.cost[row, col])


# --- distance transform -----------------------------------------------------------------


@numba.njit(cache=True)
def _squared_distance_2d(occupied: np.ndarray) -> np.ndarray:
    """Exact squared Euclidean distance transform [cells^2] (Meijster et al. 2000).

    Pass 1, along columns: g = distance to the nearest occupied cell in the same
    column (two linear sweeps). Pass 2, along rows: the lower envelope of the
    parabolas (c - p)^2 + g[r, p]^2 (Felzenszwalb and Huttenlocher 2012). Both
    passes walk memory row by row.
    """
    rows, cols = occupied.shape
    g = np.empty((rows, cols))
    for c in range(cols):
        g[0, c] = 0.0 if occupied[0, c] else _FAR
    for r in range(1, rows):
        for c in range(cols):
            g[r, c] = 0.0 if occupied[r, c] else g[r - 1, c] + 1.0
    for r in range(rows - 2, -1, -1):
        for c in range(cols):
            if g[r + 1, c] + 1.0 < g[r, c]:
                g[r, c] = g[r + 1, c] + 1.0
    d2 = np.empty((rows, cols))
    f = np.empty(cols)
    v = np.zeros(cols, dtype=np.int64)
    z = np.empty(cols + 1)
    for r in range(rows):
        for c in range(cols):
            f[c] = g[r, c] * g[r, c] if g[r, c] < _FAR else _FAR
        k = 0
        v[0] = 0
        z[0] = -np.inf
        z[1] = np.inf
        for q in range(1, cols):
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
            while s <= z[k]:
                k -= 1
                s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = np.inf
        k = 0
        for q in range(cols):
            while z[k + 1] < q:
                k += 1
            d2[r, q] = (q - v[k]) * (q - v[k]) + f[v[k]]
    return d2


def distance_transform(occupied: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance [cells] from each cell centre to the nearest occupied cell centre.

    ``inf`` everywhere when no cell is occupied.
    """
    if occupied.size == 0:
        return np.zeros(occupied.shape)
    d2: np.ndarray = _squared_distance_2d(np.ascontiguousarray(occupied, dtype=np.bool_))
    dist: np.ndarray = np.sqrt(d2)
    dist[d2 >= _FAR / 2] = np.inf
    return dist


# --- inflation ---------------------------------------------------------------------------


def inflation_cost(
    distance: np.ndarray, inscribed_radius: float, inflation_radius: float, cost_scaling_factor: float
) -> np.ndarray:
    """``costmap_2d`` inflation: the uint8 cost of cells at ``distance`` [m] from the nearest obstacle.

    ``inscribed_radius`` and ``inflation_radius`` in [m], ``cost_scaling_factor`` in [1/m].
    Like ROS, the exponential is truncated to an integer. Radii compare with a 1e-9 m
    tolerance, so a cell exactly 7 x 0.05 m away is within an inscribed radius of 0.35 m.
    """
    cost = np.zeros(distance.shape, dtype=np.uint8)  # FREE_SPACE
    band = distance <= inflation_radius + _TOL
    decay = MAX_INFLATED_COST * np.exp(-cost_scaling_factor * (distance[band] - inscribed_radius))
    cost[band] = np.floor(np.minimum(decay, MAX_INFLATED_COST))
    cost[distance <= inscribed_radius + _TOL] = INSCRIBED_INFLATED_OBSTACLE
    cost[distance == 0.0] = LETHAL_OBSTACLE
    return cost


def make_costmap(
    occupied: np.ndarray,
    geometry: GridGeometry,
    inscribed_radius: float,
    inflation_radius: float,
    cost_scaling_factor: float,
) -> Costmap:
    """Inflate an occupancy grid into a :class:`Costmap` (radii in [m], factor in [1/m])."""
    distance = distance_transform(occupied) * geometry.resolution
    cost = inflation_cost(distance, inscribed_radius, inflation_radius, cost_scaling_factor)
    return Costmap(geometry=geometry, cost=cost, distance=distance)


# --- obstacle layer (LiDAR) ------------------------------------------------------------------


HIT_DEPTH = 1e-3  # [m] far below any obstacle's thickness, far above a return's rounding error


@numba.njit(cache=True)
def _raytrace_update(
    marks: np.ndarray,
    origin_x: float,
    origin_y: float,
    resolution: float,
    x0: float,
    y0: float,
    end_x: np.ndarray,
    end_y: np.ndarray,
    clear_to_x: np.ndarray,
    clear_to_y: np.ndarray,
    is_mark: np.ndarray,
) -> None:
    """Clear the cells each beam crosses (Bresenham, end cell excluded), then mark the hits."""
    rows, cols = marks.shape
    r0 = math.floor((y0 - origin_y) / resolution)
    c0 = math.floor((x0 - origin_x) / resolution)
    for i in range(end_x.shape[0]):
        r1 = math.floor((clear_to_y[i] - origin_y) / resolution)
        c1 = math.floor((clear_to_x[i] - origin_x) / resolution)
        dr = abs(r1 - r0)
        dc = abs(c1 - c0)
        sr = 1 if r1 > r0 else -1
        sc = 1 if c1 > c0 else -1
        err = dc - dr
        r, c = r0, c0
        while r != r1 or c != c1:
            if 0 <= r < rows and 0 <= c < cols:
                marks[r, c] = False
            e2 = 2 * err
            if e2 > -dr:
                err -= dr
                c += sc
            if e2 < dc:
                err += dc
                r += sr
    for i in range(end_x.shape[0]):
        if is_mark[i]:
            r = math.floor((end_y[i] - origin_y) / resolution)
            c = math.floor((end_x[i] - origin_x) / resolution)
            if 0 <= r < rows and 0 <= c < cols:
                marks[r, c] = True


class ObstacleLayer:
    """LiDAR obstacles on a world-fixed grid, like ``costmap_2d``'s obstacle layer.

    Each scan first clears the cells its beams pass through (up to ``raytrace_range``
    [m]; a beam with no return clears its whole length within that range), then
    marks the returns closer than ``obstacle_range`` [m]. Marks outside the field of
    view persist until a recovery clears them.
    """

    def __init__(self, geometry: GridGeometry, obstacle_range: float, raytrace_range: float) -> None:
        self.geometry = geometry
        self.obstacle_range = obstacle_range  # [m]
        self.raytrace_range = raytrace_range  # [m]
        self.marks = np.zeros(geometry.shape, dtype=np.bool_)

    def update(
        self,
        pose: tuple[float, float, float],
        ranges: np.ndarray,
        beam_angles: np.ndarray,
        range_max: float,
    ) -> None:
        """Apply one scan taken at ``pose`` (x, y [m], theta [rad]); ranges [m], angles [rad] robot frame."""
        x, y, theta = pose
        hit = ranges < range_max - 1e-9
        world_angle = theta + beam_angles
        cos_a, sin_a = np.cos(world_angle), np.sin(world_angle)
        # the mark goes HIT_DEPTH past the return, into the obstacle: the simulated walls of a map lie on
        # cell boundaries, where the return's own cell is the free cell in front of the wall half the time
        # (a third of room02's marks), which moved walls one cell inwards and closed passages
        reach = ranges + HIT_DEPTH
        end_x, end_y = x + reach * cos_a, y + reach * sin_a
        clear_len = np.minimum(ranges, self.raytrace_range)
        is_mark = hit & (ranges <= self.obstacle_range)
        g = self.geometry
        _raytrace_update(
            self.marks, g.origin[0], g.origin[1], g.resolution, x, y,
            end_x, end_y, x + clear_len * cos_a, y + clear_len * sin_a, is_mark,
        )  # fmt: skip

    def clear_outside(self, center: tuple[float, float], side: float) -> None:
        """Forget every mark outside the axis-aligned square of ``side`` [m] centred on ``center``."""
        g = self.geometry
        r0, c0 = g.cell_of(center[0] - side / 2, center[1] - side / 2)
        r1, c1 = g.cell_of(center[0] + side / 2, center[1] + side / 2)
        keep = np.zeros_like(self.marks)
        rs, cs = slice(max(r0, 0), max(r1 + 1, 0)), slice(max(c0, 0), max(c1 + 1, 0))
        keep[rs, cs] = self.marks[rs, cs]
        self.marks = keep

    def clear_inside(self, center: tuple[float, float], side: float) -> None:
        """Forget every mark inside the axis-aligned square of ``side`` [m] centred on ``center``
        (Nav2's ClearCostmapAroundRobot; :meth:`clear_outside` is ROS 1's clear_costmap_recovery)."""
        g = self.geometry
        r0, c0 = g.cell_of(center[0] - side / 2, center[1] - side / 2)
        r1, c1 = g.cell_of(center[0] + side / 2, center[1] + side / 2)
        self.marks[max(r0, 0) : max(r1 + 1, 0), max(c0, 0) : max(c1 + 1, 0)] = False

    def reset(self) -> None:
        self.marks[:] = False


def window_geometry(
    geometry: GridGeometry, center: tuple[float, float], side: float
) -> tuple[GridGeometry, int, int]:
    """A square window of ``side`` [m] snapped to ``geometry``'s cells, centred near ``center``.

    Returns the window geometry and the (row, col) of its cell (0, 0) in ``geometry``
    (either may be negative or past the edge: the window may overhang the grid).
    """
    n = max(1, round(side / geometry.resolution))
    row_c, col_c = geometry.cell_of(*center)
    row0, col0 = row_c - n // 2, col_c - n // 2
    origin = (
        geometry.origin[0] + col0 * geometry.resolution,
        geometry.origin[1] + row0 * geometry.resolution,
    )
    return GridGeometry(resolution=geometry.resolution, origin=origin, shape=(n, n)), row0, col0


def crop(data: np.ndarray, row0: int, col0: int, rows: int, cols: int) -> np.ndarray:
    """``data[row0:row0+rows, col0:col0+cols]`` with cells past the edge read as False."""
    out = np.zeros((rows, cols), dtype=data.dtype)
    r_lo, c_lo = max(row0, 0), max(col0, 0)
    r_hi, c_hi = min(row0 + rows, data.shape[0]), min(col0 + cols, data.shape[1])
    if r_lo < r_hi and c_lo < c_hi:
        out[r_lo - row0 : r_hi - row0, c_lo - col0 : c_hi - col0] = data[r_lo:r_hi, c_lo:c_hi]
    return out


def local_costmap(
    marks: np.ndarray,
    geometry: GridGeometry,
    center: tuple[float, float],
    side: float,
    inscribed_radius: float,
    inflation_radius: float,
    cost_scaling_factor: float,
) -> Costmap:
    """Rolling-window costmap of ``side`` [m] around ``center`` from the obstacle marks alone.

    Marks up to ``inflation_radius`` outside the window still inflate into it.
    """
    window, row0, col0 = window_geometry(geometry, center, side)
    pad = math.ceil(inflation_radius / geometry.resolution)
    n = window.shape[0]
    occupied = crop(marks, row0 - pad, col0 - pad, n + 2 * pad, n + 2 * pad)
    distance = distance_transform(occupied)[pad : pad + n, pad : pad + n] * geometry.resolution
    cost = inflation_cost(distance, inscribed_radius, inflation_radius, cost_scaling_factor)
    return Costmap(geometry=window, cost=cost, distance=distance)


def pad_grid(
    occupied: np.ndarray, geometry: GridGeometry, padding: float, *, fill: bool = False
) -> tuple[np.ndarray, GridGeometry]:
    """Grow a grid by ``padding`` [m] on every side: free cells, or occupied ones with ``fill``
    (a world enclosed by walls: beyond its edge is wall, not open floor)."""
    n = math.ceil(padding / geometry.resolution)
    origin = (geometry.origin[0] - n * geometry.resolution, geometry.origin[1] - n * geometry.resolution)
    grown = np.pad(occupied, n, constant_values=fill)
    return grown, GridGeometry(resolution=geometry.resolution, origin=origin, shape=grown.shape)
