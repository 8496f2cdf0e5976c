"""Global planner: optimal against a plain reference Dijkstra; clear "no path" results."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from prsa_cli.planners.config import GlobalPlannerConfig
from prsa_cli.planners.costmap import Costmap, GridGeometry
from prsa_cli.planners.global_planner import grid_path, plan

NEUTRAL, FACTOR, LETHAL = 50.0, 3.0, 253


def reference_dijkstra(cost: np.ndarray, start, goal) -> float:
    """Textbook Dijkstra over an explicit edge list, written independently of the planner.

    Edge rules (the documented planner model): 8 neighbours; entering cell b costs
    step_length * (NEUTRAL + FACTOR * cost[b]); cells >= LETHAL cannot be entered;
    a diagonal step needs both side cells passable.
    """
    rows, cols = cost.shape

    def passable(r: int, c: int) -> bool:
        return 0 <= r < rows and 0 <= c < cols and bool(cost[r, c] < LETHAL)

    edges: dict[tuple[int, int], list[tuple[tuple[int, int], float]]] = {}
    for r in range(rows):
        for c in range(cols):
            out = []
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr, dc) == (0, 0) or not passable(r + dr, c + dc):
                        continue
                    if dr and dc and not (passable(r + dr, c) and passable(r, c + dc)):
                        continue
                    length = math.sqrt(2.0) if dr and dc else 1.0
                    out.append(((r + dr, c + dc), length * (NEUTRAL + FACTOR * float(cost[r + dr, c + dc]))))
            edges[(r, c)] = out
    best = {start: 0.0}
    queue = [(0.0, start)]
    done = set()
    while queue:
        d, u = heapq.heappop(queue)
        if u in done:
            continue
        done.add(u)
        if u == goal:
            return d
        for v, w in edges[u]:
            if d + w < best.get(v, math.inf):
                best[v] = d + w
                heapq.heappush(queue, (d + w, v))
    return math.inf


def path_cost(cost: np.ndarray, cells) -> float:
    total = 0.0
    for (r0, c0), (r1, c1) in itertools.pairwise(cells):
        assert max(abs(r1 - r0), abs(c1 - c0)) == 1, "path cells must be neighbours"
        assert cost[r1, c1] < LETHAL
        length = math.sqrt(2.0) if r1 != r0 and c1 != c0 else 1.0
        total += length * (NEUTRAL + FACTOR * float(cost[r1, c1]))
    return total


def random_grid(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(3, 16, size=2))
    cost = rng.integers(0, 253, size=shape).astype(np.uint8)
    cost[rng.random(shape) < 0.25] = 254
    return cost


@pytest.mark.parametrize("seed", range(60))
@pytest.mark.parametrize("astar", [False, True])
def test_optimal_against_reference_dijkstra(seed, astar):
    cost = random_grid(seed)
    rng = np.random.default_rng(1000 + seed)
    free = np.argwhere(cost < LETHAL)
    if len(free) < 2:
        pytest.skip("no two free cells")
    i, j = rng.choice(len(free), size=2, replace=False)
    start, goal = (int(free[i, 0]), int(free[i, 1])), (int(free[j, 0]), int(free[j, 1]))
    expected = reference_dijkstra(cost, start, goal)
    cells, total = grid_path(cost, start, goal, NEUTRAL, FACTOR, LETHAL, astar)
    if math.isinf(expected):
        assert cells is None and math.isinf(total)
        return
    assert cells is not None
    assert cells[0] == start and cells[-1] == goal
    assert total == pytest.approx(expected, rel=1e-12)
    assert path_cost(cost, cells) == pytest.approx(total, rel=1e-12)


def test_straight_line_in_free_space_by_hand():
    cost = np.zeros((5, 5), dtype=np.uint8)
    cells, total = grid_path(cost, (0, 0), (4, 4), NEUTRAL, FACTOR, LETHAL, astar=False)
    assert cells == [(k, k) for k in range(5)]
    assert total == pytest.approx(4 * math.sqrt(2.0) * NEUTRAL)


def test_costly_cells_are_avoided_when_a_detour_is_cheaper():
    cost = np.zeros((3, 5), dtype=np.uint8)
    cost[1, 1:4] = 200  # the straight row 1 is expensive: going around row 0 is cheaper
    cells, total = grid_path(cost, (1, 0), (1, 4), NEUTRAL, FACTOR, LETHAL, astar=True)
    assert cells is not None and all(cost[r, c] == 0 for r, c in cells)
    assert total == pytest.approx((2 * math.sqrt(2.0) + 2) * NEUTRAL)


def _costmap(cost: np.ndarray) -> Costmap:
    geo = GridGeometry(0.1, (0.0, 0.0), cost.shape)
    return Costmap(geo, cost, np.zeros(cost.shape))


def test_goal_inside_an_obstacle_is_a_clear_no_path():
    cost = np.zeros((10, 10), dtype=np.uint8)
    cost[5, 5] = 254
    result = plan(_costmap(cost), (0.05, 0.05), (0.55, 0.55), GlobalPlannerConfig())
    assert not result.ok and result.path is None and math.isinf(result.cost)
    assert "inside an obstacle" in result.reason


def test_enclosed_goal_is_unreachable_not_an_exception():
    cost = np.zeros((12, 12), dtype=np.uint8)
    cost[3:9, 3] = cost[3:9, 8] = cost[3, 3:9] = cost[8, 3:9] = 254
    for cfg in (GlobalPlannerConfig(), GlobalPlannerConfig(algorithm="astar")):
        result = plan(_costmap(cost), (0.05, 0.05), (0.55, 0.55), cfg)
        assert not result.ok and "unreachable" in result.reason


def test_goal_off_the_map_is_a_clear_no_path():
    result = plan(_costmap(np.zeros((4, 4), dtype=np.uint8)), (0.05, 0.05), (9.0, 9.0), GlobalPlannerConfig())
    assert not result.ok and "off the costmap" in result.reason


def test_world_path_runs_from_start_cell_to_the_exact_goal():
    result = plan(
        _costmap(np.zeros((10, 10), dtype=np.uint8)), (0.05, 0.05), (0.93, 0.41), GlobalPlannerConfig()
    )
    assert result.ok and result.path is not None
    assert tuple(result.path[0]) == pytest.approx((0.05, 0.05))
    assert tuple(result.path[-1]) == pytest.approx((0.93, 0.41))
    steps = np.hypot(*np.diff(result.path[:-1], axis=0).T)
    assert np.all(steps <= 0.1 * math.sqrt(2.0) + 1e-9)


def test_start_cell_in_collision_may_be_left():
    cost = np.zeros((5, 5), dtype=np.uint8)
    cost[0, 0] = 254
    cells, _ = grid_path(cost, (0, 0), (4, 4), NEUTRAL, FACTOR, LETHAL, astar=False)
    assert cells is not None and cells[0] == (0, 0)
