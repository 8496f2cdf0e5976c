"""Global path planning on a costmap: Dijkstra (NavFn-like) or A*, 8-connected.

A step from a cell to a neighbour costs ``length * (neutral_cost + cost_factor * c)``,
with ``length`` 1 (edge neighbour) or sqrt(2) (corner neighbour) [cells] and ``c``
the costmap value of the cell entered, as in ``global_planner`` (neutral_cost 50,
cost_factor 3). Cells with ``c >= lethal_cost`` (253: inscribed or lethal) cannot
be entered, and a diagonal step may not cut the corner of such a cell. The start
cell itself may be in collision (the robot is where it is); the goal cell may not.

A* uses the octile distance times ``neutral_cost``, which never overestimates the
remaining cost (every step costs at least ``length * neutral_cost``), so both
searches return a cheapest path.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numba
import numpy as np

from prsa_cli.planners.config import GlobalPlannerConfig
from prsa_cli.planners.costmap import Costmap

_SQRT2 = math.sqrt(2.0)
# 8-neighbourhood: (d_row, d_col, length [cells])
_NEIGHBOURS = np.array(
    [[-1, 0, 1.0], [1, 0, 1.0], [0, -1, 1.0], [0, 1, 1.0],
     [-1, -1, _SQRT2], [-1, 1, _SQRT2], [1, -1, _SQRT2], [1, 1, _SQRT2]]
)  # fmt: skip


@dataclass(frozen=True)
class PlanResult:
    """A global plan, or why there is none."""

    path: np.ndarray | None  # (n, 2) [m] world positions of cell centres, start to goal; None if no path
    cost: float  # [-] summed step costs (inf when no path)
    reason: str  # "ok", or a one-line explanation of the failure

    @property
    def ok(self) -> bool:
        return self.path is not None


@numba.njit(cache=True)
def _octile(r: int, c: int, gr: int, gc: int) -> float:
    dr, dc = abs(r - gr), abs(c - gc)
    return max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc)


@numba.njit(cache=True)
def _search(
    cost: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    neutral: float,
    factor: float,
    lethal: int,
    heuristic_weight: float,
    neighbours: np.ndarray,
) -> tuple[np.ndarray, float]:
    """Best-first search; returns (parent index per cell, -1 = none; cost to goal, inf if unreached)."""
    rows, cols = cost.shape
    g = np.full(rows * cols, np.inf)
    parent = np.full(rows * cols, -1, dtype=np.int64)
    closed = np.zeros(rows * cols, dtype=np.bool_)
    s = start[0] * cols + start[1]
    t = goal[0] * cols + goal[1]
    g[s] = 0.0
    heap = [(heuristic_weight * _octile(start[0], start[1], goal[0], goal[1]), s)]
    while heap:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        if u == t:
            return parent, g[t]
        ur, uc = u // cols, u % cols
        for k in range(neighbours.shape[0]):
            dr, dc, length = int(neighbours[k, 0]), int(neighbours[k, 1]), neighbours[k, 2]
            vr, vc = ur + dr, uc + dc
            if vr < 0 or vr >= rows or vc < 0 or vc >= cols or cost[vr, vc] >= lethal:
                continue
            if dr != 0 and dc != 0 and (cost[ur + dr, uc] >= lethal or cost[ur, uc + dc] >= lethal):
                continue  # no cutting the corner of an impassable cell
            v = vr * cols + vc
            g_new = g[u] + length * (neutral + factor * cost[vr, vc])
            if g_new < g[v]:
                g[v] = g_new
                parent[v] = u
                heapq.heappush(heap, (g_new + heuristic_weight * _octile(vr, vc, goal[0], goal[1]), v))
    return parent, np.inf


def grid_path(
    cost: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    neutral_cost: float,
    cost_factor: float,
    lethal_cost: int,
    astar: bool,
) -> tuple[list[tuple[int, int]] | None, float]:
    """Cheapest 8-connected cell path from ``start`` to ``goal`` (both (row, col) inside the grid).

    Returns (cells from start to goal, total cost), or (None, inf) when the goal cannot be reached.
    """
    weight = neutral_cost if astar else 0.0
    parent, total = _search(
        np.ascontiguousarray(cost, dtype=np.uint8), start, goal,
        float(neutral_cost), float(cost_factor), int(lethal_cost), weight, _NEIGHBOURS,
    )  # fmt: skip
    if not np.isfinite(total):
        return None, math.inf
    cols = cost.shape[1]
    cells = [goal]
    u = goal[0] * cols + goal[1]
    while parent[u] >= 0:
        u = int(parent[u])
        cells.append((u // cols, u % cols))
    cells.reverse()
    return cells, float(total)


def plan(
    costmap: Costmap, start: tuple[float, float], goal: tuple[float, float], cfg: GlobalPlannerConfig
) -> PlanResult:
    """Plan on ``costmap`` from world point ``start`` to ``goal`` [m]; an unreachable goal is no error."""
    geo = costmap.geometry
    s, t = geo.cell_of(*start), geo.cell_of(*goal)
    if not geo.contains(*s):
        return PlanResult(
            None, math.inf, f"the robot at ({start[0]:.2f}, {start[1]:.2f}) m is off the costmap"
        )
    if not geo.contains(*t):
        return PlanResult(None, math.inf, f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) m is off the costmap")
    if costmap.cost[t] >= cfg.lethal_cost:
        return PlanResult(
            None,
            math.inf,
            f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) m is inside an obstacle or its inscribed radius",
        )
    cells, total = grid_path(
        costmap.cost, s, t, cfg.neutral_cost, cfg.cost_factor, cfg.lethal_cost, cfg.algorithm == "astar"
    )
    if cells is None:
        return PlanResult(
            None, math.inf, f"the goal ({goal[0]:.2f}, {goal[1]:.2f}) m is unreachable on the costmap"
        )
    path = geo.centers(np.array(cells, dtype=np.int64))
    path[-1] = goal  # end exactly at the goal, not at its cell centre
    return PlanResult(path, total, "ok")
