"""Occupancy grids of worlds: rasterisation, inflation, connectivity, grid paths.

Convention: ``data[row, col]`` is the cell whose centre is
``(origin_x + (col + 0.5) * resolution, origin_y + (row + 0.5) * resolution)``, so
row 0 is at the bottom (y up, like the world frame; a ROS map image is flipped).

:func:`rasterize` is exact and conservative: a cell is occupied when a static shape
intersects the inside of the cell square (separating-axis test), so an axis-aligned
box that covers whole cells marks exactly those cells; a zero-thickness ``Segment``
marks every cell it touches, so a wall on a grid line blocks both sides.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from prsa_cli.simulator.geometry import (
    Box,
    Circle,
    Polygon,
    Segment,
    StaticShape,
    Vec2,
    WorldSpec,
    shape_bbox,
    shape_vertices,
)

BoolGrid = NDArray[np.bool_]

_EPS = 1e-9  # [m] touching is not overlapping


@dataclass(frozen=True)
class OccupancyGrid:
    """Boolean occupancy (True = occupied) on a regular grid; see the module docstring."""

    data: BoolGrid  # (rows, cols)
    resolution: float  # [m / cell]
    origin: Vec2  # [m] lower-left corner of cell (0, 0)

    @property
    def rows(self) -> int:
        return int(self.data.shape[0])

    @property
    def cols(self) -> int:
        return int(self.data.shape[1])

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding (x, y) [m]; may lie outside the grid."""
        return (
            math.floor((y - self.origin[1]) / self.resolution),
            math.floor((x - self.origin[0]) / self.resolution),
        )

    def center_of(self, row: int, col: int) -> Vec2:
        """Centre [m] of cell (row, col)."""
        return (
            self.origin[0] + (col + 0.5) * self.resolution,
            self.origin[1] + (row + 0.5) * self.resolution,
        )

    def inside(self, row: int, col: int) -> bool:
        return 0 <= row < self.rows and 0 <= col < self.cols

    def occupied_at(self, x: float, y: float) -> bool:
        """Occupancy of the cell holding (x, y); outside the grid counts as occupied."""
        r, c = self.cell_of(x, y)
        return not self.inside(r, c) or bool(self.data[r, c])

    def inflate(self, radius: float, border_occupied: bool = True) -> OccupancyGrid:
        """Grid of cells whose centre is within ``radius`` [m] of an occupied cell centre.

        With ``border_occupied`` the outside of the grid counts as occupied, so the
        free space also keeps ``radius`` from the grid's edge.
        """
        rc = radius / self.resolution
        return OccupancyGrid(_dilate(self.data, rc, border_occupied), self.resolution, self.origin)

    def components(self) -> NDArray[np.int32]:
        """Labels (rows, cols) of 8-connected free regions: 0 occupied, 1..K free components.

        A diagonal move needs at least one free orthogonal neighbour (no corner cutting).
        """
        from prsa_cli.simulator._grid_kernels import label_components

        labels = np.zeros(self.data.shape, dtype=np.int32)
        label_components(np.ascontiguousarray(self.data), labels)
        return labels

    def shortest_path(self, start: Vec2, goal: Vec2) -> list[Vec2] | None:
        """Shortest 8-connected path of cell centres [m] from ``start`` to ``goal`` over free cells.

        Returns None when either end is occupied or outside, or no path exists.
        """
        from prsa_cli.simulator._grid_kernels import dijkstra

        r0, c0 = self.cell_of(*start)
        r1, c1 = self.cell_of(*goal)
        if not (self.inside(r0, c0) and self.inside(r1, c1)):
            return None
        if self.data[r0, c0] or self.data[r1, c1]:
            return None
        cells = dijkstra(np.ascontiguousarray(self.data), r0, c0, r1, c1)
        if cells.shape[0] == 0:
            return None
        return [self.center_of(int(r), int(c)) for r, c in cells]


def grid_shape(bounds: tuple[float, float, float, float], resolution: float) -> tuple[int, int]:
    """(rows, cols) of a grid that covers ``bounds`` at ``resolution``."""
    xmin, ymin, xmax, ymax = bounds
    cols = max(1, math.ceil((xmax - xmin) / resolution - 1e-9))
    rows = max(1, math.ceil((ymax - ymin) / resolution - 1e-9))
    return rows, cols


def rasterize(world: WorldSpec, resolution: float) -> OccupancyGrid:
    """Static obstacles and walls of ``world`` on a grid over its bounds (cached per resolution)."""
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise ValueError(f"resolution must be positive, got {resolution}")
    key = f"grid:{resolution!r}"
    cached = world._cache.get(key)
    if isinstance(cached, OccupancyGrid):
        return cached
    rows, cols = grid_shape(world.bounds, resolution)
    origin = (world.bounds[0], world.bounds[1])
    data = np.zeros((rows, cols), dtype=bool)
    # boundary walls that lie on the grid's own edge add nothing: beyond the edge is
    # already "outside" (inflation treats it as occupied); others are rasterised
    edge_x = (origin[0], origin[0] + cols * resolution)
    edge_y = (origin[1], origin[1] + rows * resolution)

    def on_edge(w: Segment) -> bool:
        (ax, ay), (bx, by) = w.a, w.b
        return (ax == bx and min(abs(ax - e) for e in edge_x) < 1e-9) or (
            ay == by and min(abs(ay - e) for e in edge_y) < 1e-9
        )

    walls = [w for w in world.wall_segments() if not on_edge(w)]
    rasterize_into(data, (*world.obstacles, *walls), resolution, origin)
    grid = OccupancyGrid(data, resolution, origin)
    world._cache[key] = grid
    return grid


def rasterize_into(data: BoolGrid, shapes: Iterable[StaticShape], resolution: float, origin: Vec2) -> None:
    """Mark (in place) the cells of ``data`` whose square interior intersects any of ``shapes``."""
    rows, cols = data.shape
    h = 0.5 * resolution
    for shape in shapes:
        x0, y0, x1, y1 = shape_bbox(shape)
        c0 = max(0, math.floor((x0 - origin[0]) / resolution))
        c1 = min(cols - 1, math.ceil((x1 - origin[0]) / resolution))
        r0 = max(0, math.floor((y0 - origin[1]) / resolution))
        r1 = min(rows - 1, math.ceil((y1 - origin[1]) / resolution))
        if c0 > c1 or r0 > r1:
            continue
        xs = origin[0] + (np.arange(c0, c1 + 1) + 0.5) * resolution
        ys = origin[1] + (np.arange(r0, r1 + 1) + 0.5) * resolution
        # a shape with area must overlap the cell's interior; a zero-thickness segment only
        # has to touch the closed cell, so a wall on a grid line still blocks both sides
        e = -_EPS if isinstance(shape, Segment) else _EPS
        mx = (xs + h > x0 + e) & (xs - h < x1 - e)  # bounding-box axes of the separating-axis test
        my = (ys + h > y0 + e) & (ys - h < y1 - e)
        hit = my[:, None] & mx[None, :]
        axis_aligned_box = isinstance(shape, Box) and abs(math.sin(2.0 * shape.angle)) < 1e-12
        if axis_aligned_box or not hit.any():
            pass  # an axis-aligned box is its own bounding box
        elif isinstance(shape, Circle):
            cx, cy = shape.center
            dx = np.maximum(np.abs(xs - cx) - h, 0.0)
            dy = np.maximum(np.abs(ys - cy) - h, 0.0)
            hit &= dy[:, None] ** 2 + dx[None, :] ** 2 < (shape.radius - _EPS) ** 2
        else:
            assert isinstance(shape, Segment | Box | Polygon)
            verts = np.array(shape_vertices(shape))
            n = verts.shape[0]
            edges = range(1) if n == 2 else range(n)
            for i in edges:
                a = verts[i]
                b = verts[(i + 1) % n]
                nx, ny = b[1] - a[1], a[0] - b[0]
                norm = math.hypot(nx, ny)
                nx, ny = nx / norm, ny / norm
                proj = verts @ np.array([nx, ny])
                pmin, pmax = proj.min(), proj.max()
                ext = h * (abs(nx) + abs(ny))
                cproj = ys[:, None] * ny + xs[None, :] * nx
                hit &= (cproj - ext < pmax - e) & (cproj + ext > pmin + e)
        data[r0 : r1 + 1, c0 : c1 + 1] |= hit


def _dilate(mask: BoolGrid, radius_cells: float, border: bool) -> BoolGrid:
    """Disc dilation: cells within ``radius_cells`` (centre to centre) of a True cell."""
    R = math.floor(radius_cells + 1e-9)
    if R <= 0:
        return mask.copy()
    rows, cols = mask.shape
    pad = np.full((rows + 2 * R, cols + 2 * R), border, dtype=bool)
    pad[R : R + rows, R : R + cols] = mask
    # horizontal running sums: any(pad[k, j - w : j + w + 1]) via a cumulative sum
    cs = np.zeros((pad.shape[0], pad.shape[1] + 1), dtype=np.int32)
    np.cumsum(pad, axis=1, out=cs[:, 1:])
    out = np.zeros((rows, cols), dtype=bool)
    for di in range(-R, R + 1):
        w = math.floor(math.sqrt(max(radius_cells * radius_cells - di * di, 0.0)) + 1e-9)
        # output col j (pad col j + R) sees pad cols [j + R - w, j + R + w]
        lo = np.arange(cols) + R - w
        hi = np.arange(cols) + R + w + 1
        rows_pad = cs[R + di : R + di + rows]
        out |= (rows_pad[:, hi] - rows_pad[:, lo]) > 0
    return out
