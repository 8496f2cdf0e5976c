"""Closed-loop runs of MoveBase and APF in an independent toy world (tests/planners/toy_world.py).

These hold without the env: the U-shaped trap leaves APF lost while MoveBase goes
round it, and every "no path" case ends in a clear give-up, never an exception or a hang.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from prsa_cli.planners.apf import apf_command
from prsa_cli.planners.config import APFConfig, MoveBaseConfig
from prsa_cli.planners.costmap import GridGeometry, pad_grid
from prsa_cli.planners.movebase import MoveBase, RobotModel, Scan
from tests.planners.toy_world import D_COLL, ToyWorld, room, u_trap_room

GOAL_RADIUS = 0.3  # [m]
ROBOT = RobotModel(radius=0.3, v_max=0.5, w_max=0.8, dt=0.1)


def make_movebase(map_world: ToyWorld, cfg: MoveBaseConfig | None = None) -> MoveBase:
    occupied, origin = map_world.occupancy(0.05)
    occupied, geometry = pad_grid(occupied, GridGeometry(0.05, origin, occupied.shape), 1.0)
    return MoveBase(cfg or MoveBaseConfig(), ROBOT, occupied, geometry)


def run_movebase(world: ToyWorld, stack: MoveBase, start, goal, steps: int) -> tuple[str, int]:
    stack.reset(goal)
    world.pose, world.v, world.w = start, 0.0, 0.0
    for k in range(steps):
        scan = Scan(world.pose, (world.v, world.w), world.scan(), world.beam_angles, world.range_max)
        v, w = stack.step(scan)
        assert 0.0 <= v <= ROBOT.v_max and abs(w) <= ROBOT.w_max
        world.step(v, w)
        if world.clearance() <= D_COLL:
            return "collision", k
        if math.dist(world.pose[:2], goal) <= GOAL_RADIUS:
            return "success", k
        if stack.gave_up:
            return "no_path", k
    return "lost", steps


def run_apf(world: ToyWorld, start, goal, steps: int, cfg: APFConfig | None = None) -> str:
    world.pose, world.v, world.w = start, 0.0, 0.0
    for _ in range(steps):
        x, y, th = world.pose
        bearing = math.remainder(math.atan2(goal[1] - y, goal[0] - x) - th, math.tau)
        v, w = apf_command(
            world.scan(), world.beam_angles, world.range_max, math.dist((x, y), goal), bearing,
            ROBOT.radius, ROBOT.v_max, ROBOT.w_max, cfg or APFConfig(),
        )  # fmt: skip
        world.step(v, w)
        if world.clearance() <= D_COLL:
            return "collision"
        if math.dist(world.pose[:2], goal) <= GOAL_RADIUS:
            return "success"
    return "lost"


START, GOAL_BEHIND_U = (2.0, 5.0, 0.0), (8.5, 5.0)


def test_u_trap_leaves_apf_lost_and_movebase_escapes():
    world = u_trap_room()
    assert run_apf(world, START, GOAL_BEHIND_U, steps=1200) == "lost"
    assert 4.0 < world.pose[0] < 7.0 and 3.0 < world.pose[1] < 7.0  # stuck inside the U
    outcome, _ = run_movebase(world, make_movebase(world), START, GOAL_BEHIND_U, steps=1200)
    assert outcome == "success"


@pytest.mark.parametrize("goal", [(8.5, 8.0), (1.0, 8.5), (5.0, 1.2)])
def test_both_reach_goals_in_an_empty_room(goal):
    world = room(10.0, 10.0)
    assert run_apf(world, (1.0, 1.0, 0.0), goal, steps=800) == "success"
    assert run_movebase(world, make_movebase(world), (1.0, 1.0, 0.0), goal, steps=800)[0] == "success"


def test_goal_inside_an_obstacle_gives_up_at_once():
    world = room(10.0, 10.0, [(6.0, 6.0, 7.0, 7.0)])
    stack = make_movebase(world)
    outcome, k = run_movebase(world, stack, (1.0, 1.0, 0.0), (6.5, 6.5), steps=50)
    assert (outcome, k) == ("no_path", 0)
    assert stack.status == "no_path"
    assert stack.give_up_reason is not None and "inside an obstacle" in stack.give_up_reason
    assert stack.give_up_trigger == "static"


def test_goal_enclosed_by_walls_gives_up_at_once():
    box = [(6.0, 6.0, 8.0, 6.2), (6.0, 7.8, 8.0, 8.0), (6.0, 6.0, 6.2, 8.0), (7.8, 6.0, 8.0, 8.0)]
    world = room(10.0, 10.0, box)
    stack = make_movebase(world)
    outcome, k = run_movebase(world, stack, (1.0, 1.0, 0.0), (7.0, 7.0), steps=50)
    assert (outcome, k) == ("no_path", 0)
    assert stack.give_up_reason is not None and "unreachable" in stack.give_up_reason


@pytest.mark.parametrize(("fallback", "trigger"), [(True, "controller"), (False, "planner")])
def test_a_passage_blocked_by_an_unmapped_obstacle_runs_the_recoveries_then_gives_up(fallback, trigger):
    # with the static-map fallback the plan runs through the block and the DWA finds no way
    # (controller); without it, the marked costmap has no plan (planner)
    divider = [(4.9, 0.0, 5.1, 4.4), (4.9, 5.6, 5.1, 10.0)]
    mapped = room(10.0, 10.0, divider)
    real = room(10.0, 10.0, [*divider, (4.9, 4.4, 5.1, 5.6)])  # seen only through the LiDAR
    cfg = MoveBaseConfig.model_validate({"global_planner": {"static_fallback": fallback}})
    stack = make_movebase(mapped, cfg)
    outcome, k = run_movebase(real, stack, START, (8.0, 5.0), steps=1000)
    assert outcome == "no_path" and k < 700
    assert stack.recoveries_run == list(MoveBaseConfig().recovery.behaviors)
    assert stack.give_up_reason is not None
    assert "no path" in stack.give_up_reason and "4 recovery behaviours" in stack.give_up_reason
    assert stack.give_up_trigger == trigger and (stack.fallback_plans > 0) == fallback
    assert real.clearance() > D_COLL
    # after giving up every command is a stop
    scan = Scan(real.pose, (0.0, 0.0), real.scan(), real.beam_angles, real.range_max)
    assert stack.step(scan) == (0.0, 0.0)


def test_a_robot_that_cannot_move_gives_up_for_oscillation():
    # the world never moves the robot (stuck wheels): only the oscillation check can fire (on, as in
    # TurtleBot3's config; move_base's default 0 s is off), and with no recovery behaviours its first
    # firing gives up, after oscillation_timeout (10 s = 100 steps)
    world = room(10.0, 10.0)
    recovery = {"behaviors": [], "oscillation_timeout": 10.0, "oscillation_distance": 0.2}
    stack = make_movebase(world, MoveBaseConfig.model_validate({"recovery": recovery}))
    stack.reset((8.0, 5.0))
    world.pose = START
    for _ in range(150):
        stack.step(Scan(world.pose, (0.0, 0.0), world.scan(), world.beam_angles, world.range_max))
    assert stack.gave_up and stack.give_up_trigger == "oscillation"
    assert stack.give_up_reason is not None and "moved < 0.2 m in 10 s" in stack.give_up_reason


def test_a_passage_that_clears_is_taken_after_the_obstacle_leaves():
    divider = [(4.9, 0.0, 5.1, 4.4), (4.9, 5.6, 5.1, 10.0)]
    mapped = room(10.0, 10.0, divider)
    blocked = room(10.0, 10.0, [*divider, (4.9, 4.4, 5.1, 5.6)])
    stack = make_movebase(mapped)
    stack.reset((8.0, 5.0))
    blocked.pose = START
    for _ in range(60):  # the blocker is seen and the robot waits in front of it
        scan = Scan(
            blocked.pose, (blocked.v, blocked.w), blocked.scan(), blocked.beam_angles, blocked.range_max
        )
        blocked.step(*stack.step(scan))
    assert not stack.gave_up and blocked.pose[0] < 4.0
    opened = room(10.0, 10.0, divider)  # the blocker moves away: the LiDAR clears its cells
    opened.pose, opened.v, opened.w = blocked.pose, blocked.v, blocked.w
    for _ in range(600):
        scan = Scan(opened.pose, (opened.v, opened.w), opened.scan(), opened.beam_angles, opened.range_max)
        opened.step(*stack.step(scan))
        assert opened.clearance() > D_COLL
        if math.dist(opened.pose[:2], (8.0, 5.0)) <= GOAL_RADIUS:
            break
    assert math.dist(opened.pose[:2], (8.0, 5.0)) <= GOAL_RADIUS


def test_step_times_separate_replan_and_local_control():
    world = room(10.0, 10.0)
    stack = make_movebase(
        world, MoveBaseConfig.model_validate({"global_planner": {"planner_frequency": 1.0}})
    )
    stack.reset((8.0, 8.0))
    world.pose = (1.0, 1.0, 0.0)
    replans = 0
    for _ in range(25):
        scan = Scan(world.pose, (world.v, world.w), world.scan(), world.beam_angles, world.range_max)
        world.step(*stack.step(scan))
        assert stack.times.local is not None
        replans += stack.times.replan is not None
    assert replans == 3  # at t = 0, 1 and 2 s (planner_frequency 1 Hz, dt 0.1 s)
    assert stack.times.local is not None
    assert np.isfinite(stack.times.local)


def test_with_move_base_default_oscillation_timeout_a_stuck_robot_never_gives_up():
    world = room(10.0, 10.0)
    stack = make_movebase(world)  # oscillation_timeout 0 s: the check is off
    stack.reset((8.0, 5.0))
    world.pose = START
    for _ in range(300):
        stack.step(Scan(world.pose, (0.0, 0.0), world.scan(), world.beam_angles, world.range_max))
    assert not stack.gave_up and stack.recoveries_run == []
