"""The clear-around recovery and the static-map fallback, on hand-built costmaps.

A 6 m x 4 m room split at x = 3 m by a wall with a 1.0 m gap (y in [1.5, 2.5] m): with the
0.4 m inscribed radius, the free band through the gap is 0.2 m wide, so one obstacle mark at
the gap's centre closes it. The scans are empty (no beams), so no ray tracing clears the mark:
only a recovery or the fallback can.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from prsa_cli.planners.config import MoveBaseConfig
from prsa_cli.planners.costmap import GridGeometry, ObstacleLayer, pad_grid
from prsa_cli.planners.global_planner import plan
from prsa_cli.planners.movebase import MoveBase, RobotModel, Scan
from tests.planners.toy_world import room

ROBOT = RobotModel(radius=0.3, v_max=0.5, w_max=0.8, dt=0.1)
GAP = (3.0, 2.0)  # [m] centre of the gap
NEXT_TO_GAP = (2.7, 2.0, 0.0)  # [m, m, rad] 0.3 m before it: the mark is inside a 1.0 m square
FAR = (0.8, 2.0, 0.0)  # 2.2 m before it
GOAL = (5.0, 2.0)


def stack_for(gap: bool, **recovery: object) -> MoveBase:
    divider = [(2.9, 0.0, 3.1, 1.5), (2.9, 2.5, 3.1, 4.0)] if gap else [(2.9, 0.0, 3.1, 4.0)]
    occupied, origin = room(6.0, 4.0, divider).occupancy(0.05)
    occupied, geometry = pad_grid(occupied, GridGeometry(0.05, origin, occupied.shape), 1.0)
    fallback = bool(recovery.pop("fallback", True))
    cfg = MoveBaseConfig.model_validate(
        {"global_planner": {"static_fallback": fallback}, "recovery": recovery}
    )
    return MoveBase(cfg, ROBOT, occupied, geometry)


def mark(stack: MoveBase, xy: tuple[float, float]) -> None:
    stack.layer.marks[stack.geometry.cell_of(*xy)] = True


def empty_scan(pose: tuple[float, float, float]) -> Scan:
    return Scan(pose, (0.0, 0.0), np.zeros(0), np.zeros(0), 3.5)


def test_one_mark_closes_the_gap_that_the_static_map_leaves_open() -> None:
    stack = stack_for(gap=True)
    assert plan(stack.global_costmap(), GOAL, NEXT_TO_GAP[:2], stack.cfg.global_planner).ok
    mark(stack, GAP)
    assert not plan(stack.global_costmap(), NEXT_TO_GAP[:2], GOAL, stack.cfg.global_planner).ok


@pytest.mark.parametrize(
    ("behavior", "reopens"),
    [("clear_around", True), ("aggressive_reset", False), ("conservative_reset", False)],
)
def test_only_the_clear_around_recovery_reopens_a_gap_closed_next_to_the_robot(behavior, reopens) -> None:
    # ROS 1's resets forget the marks OUTSIDE a square (1.6 m, 3 m): the mark 0.3 m away stays
    stack = stack_for(gap=True, behaviors=[behavior], planner_patience=0.0, fallback=False)
    stack.reset(GOAL)
    mark(stack, GAP)
    stack.step(empty_scan(NEXT_TO_GAP))  # no plan: the path stays None
    stack.step(empty_scan(NEXT_TO_GAP))  # past the patience: the behaviour runs
    assert stack.recoveries_run == [behavior]
    assert bool(stack.layer.marks.any()) is not reopens
    stack.step(empty_scan(NEXT_TO_GAP))
    assert (stack.path is not None) is reopens
    assert stack.fallback_plans == 0


def test_clear_around_keeps_the_marks_outside_its_square() -> None:
    stack = stack_for(gap=True)
    mark(stack, GAP)
    mark(stack, (3.6, 2.0))  # 0.9 m from the robot: outside the 1.0 m square
    stack.layer.clear_inside(NEXT_TO_GAP[:2], 1.0)
    assert not stack.layer.marks[stack.geometry.cell_of(*GAP)]
    assert stack.layer.marks[stack.geometry.cell_of(3.6, 2.0)]


def test_the_fallback_plans_on_the_static_map_when_the_marks_close_every_way() -> None:
    stack = stack_for(gap=True)
    stack.reset(GOAL)
    mark(stack, GAP)
    stack.step(empty_scan(FAR))
    assert not stack.gave_up and stack.fallback_plans == 1 and stack.path is not None
    # the plan goes through the gap the mark closed: within a cell of its centre line
    through = stack.path[np.abs(stack.path[:, 0] - GAP[0]) < 0.1]
    assert len(through) > 0 and np.all(np.abs(through[:, 1] - GAP[1]) <= 0.1 + 1e-9)


def test_without_a_static_path_it_gives_up_at_once_fallback_or_not() -> None:
    for fallback in (True, False):
        stack = stack_for(gap=False, fallback=fallback)
        stack.reset(GOAL)
        stack.step(empty_scan(FAR))
        assert stack.gave_up and stack.give_up_trigger == "static" and stack.fallback_plans == 0
        assert stack.give_up_reason is not None and "(static map)" in stack.give_up_reason


@pytest.mark.parametrize("facing", [0.0, math.pi, math.pi / 2, -math.pi / 2])
def test_a_return_on_a_cell_boundary_marks_the_obstacle_cell_not_the_free_one(facing) -> None:
    # a 2 m square grid, a wall filling the cells beyond 0.5 m of the robot on the side it faces;
    # the beam returns exactly at the wall face, a cell boundary: the mark is the wall's first cell
    geometry = GridGeometry(0.05, (-1.0, -1.0), (40, 40))
    layer = ObstacleLayer(geometry, 2.5, 3.0)
    layer.update((0.0, 0.0, facing), np.array([0.5]), np.array([0.0]), 3.5)
    wall_x, wall_y = 0.5 * math.cos(facing) * 1.02, 0.5 * math.sin(facing) * 1.02  # 1 cm into the wall
    assert [tuple(int(v) for v in rc) for rc in np.argwhere(layer.marks)] == [
        geometry.cell_of(wall_x, wall_y)
    ]
