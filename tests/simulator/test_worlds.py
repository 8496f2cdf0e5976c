"""The paper's named worlds: sizes, contents, rendering, and 100+ reachable evaluation tasks."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from prsa_cli.simulator.catalog import DENV0_SCENARIOS, builtin_world_names, load_world
from prsa_cli.simulator.geometry import Box
from prsa_cli.simulator.physics import OBSTACLE_FILTER, STATIC_FILTER, static_space
from prsa_cli.simulator.render import OBSTACLE, ROBOT, render
from prsa_cli.simulator.simulator import D_COLL, Simulator
from prsa_cli.simulator.tasks import (
    DEFAULT_CLEARANCE,
    PATH_CLEARANCE,
    dynamic_lanes,
    evaluation_tasks,
    reachability,
)
from tests.simulator.conftest import follow_path
from tests.simulator.test_simulator import footprint_penetration

# paper, section 5.1 and Fig. 6: (width, height) [m], walls; denv0's size is our choice
EXPECTED = {
    "train": ((10, 10), True),
    "senv0": ((13, 13), True),
    "senv1": ((15, 15), True),
    "senv2": ((8, 15), True),
    "senv3": ((20, 20), False),
    "denv0": ((12, 12), True),
}


def test_catalog_lists_the_paper_worlds() -> None:
    assert builtin_world_names() == list(EXPECTED)
    assert DENV0_SCENARIOS == {"S": 0.0, "D1": 0.2, "D2": 0.4}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_world_matches_the_paper_description(name: str) -> None:
    world = load_world(name)
    (w, h), walls = EXPECTED[name]
    assert (world.width, world.height) == (w, h) and world.walls == walls
    assert load_world(name) is world  # loaded once, shared
    n = len(world.obstacles)
    assert {"senv0": n == 0, "senv1": 3 <= n <= 8, "senv2": n >= 14, "train": 6 <= n <= 12}.get(name, True)
    if name == "senv2":  # crowded: obstacles cover a much larger share than in senv1
        dens = {k: reachability(load_world(k)).grid.data.mean() for k in ("senv1", "senv2")}
        assert dens["senv2"] > 2 * dens["senv1"]
    assert bool(world.dynamic) == (name == "denv0")
    if name == "denv0":
        assert len(world.dynamic) >= 4
        # narrow passages: doorways in the partitions between 1.0 and 1.7 m
        walls_y2 = sorted(
            (o for o in world.obstacles if isinstance(o, Box) and abs(o.center[1] - 2) < 1e-9),
            key=lambda b: b.center[0],
        )
        gaps = [
            b.center[0] - b.size[0] / 2 - (a.center[0] + a.size[0] / 2)
            for a, b in itertools.pairwise(walls_y2)
        ]
        assert gaps and all(1.0 <= g <= 1.7 for g in gaps)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_world_renders(name: str) -> None:
    world = load_world(name)
    sim = Simulator(world)
    task = evaluation_tasks(world, 1)[0]
    sim.reset(task.start, np.random.default_rng(0))
    for _ in range(20):
        sim.step(0.3, 0.2)
    img = sim.render(goal=task.goal)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] == pytest.approx(800, abs=2) or img.shape[1] == pytest.approx(800, abs=2)
    colors = {tuple(c) for c in img.reshape(-1, 3)[::7].tolist()}
    assert ROBOT in colors
    assert (OBSTACLE in colors) == bool(world.obstacles)
    # the robot is drawn where it is: 0.15 m behind its centre (off the heading mark) is robot-coloured
    s = img.shape[1] / (world.width + 0.8)
    bx, by = sim.pose.x - 0.15 * math.cos(sim.pose.theta), sim.pose.y - 0.15 * math.sin(sim.pose.theta)
    px = round((bx - world.bounds[0] + 0.4) * s)
    py = round((world.bounds[3] + 0.4 - by) * s)
    assert tuple(img[py, px]) == ROBOT
    again = render(world, pose=sim.pose)
    assert again.shape == img.shape


@pytest.mark.parametrize("name", list(EXPECTED))
def test_evaluation_tasks_are_fixed_clear_and_reachable(name: str) -> None:
    world = load_world(name)
    tasks = evaluation_tasks(world, 120, seed=0)
    assert len(tasks) == 120
    assert tasks == evaluation_tasks(world, 120, seed=0)  # fixed
    assert tasks[0] != evaluation_tasks(world, 1, seed=1)[0]
    space = static_space(world.static_shapes())
    reach = reachability(world)
    lanes = dynamic_lanes(world)
    for t in tasks:
        for p in (t.start[:2], t.goal):
            q = space.point_query_nearest(p, 1e9, STATIC_FILTER)
            assert q is not None
            assert q.distance >= DEFAULT_CLEARANCE - 1e-9  # pymunk: clear of static obstacles
            for lane in lanes:  # and of the dynamic obstacles' lanes
                lane_space = static_space((lane,))
                lane_q = lane_space.point_query_nearest(p, 1e9, OBSTACLE_FILTER)
                assert lane_q is not None
                assert lane_q.distance >= DEFAULT_CLEARANCE - 1e-9
        assert reach.label_at(*t.start[:2]) == reach.label_at(*t.goal) > 0
        assert math.dist(t.start[:2], t.goal) >= 0.5
        assert any(r.contains(*t.start[:2]) for r in world.spawn_regions)
        assert any(r.contains(*t.goal) for r in world.goal_regions)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_a_scripted_robot_reaches_evaluation_goals_without_collision(name: str) -> None:
    """Independent check of reachability: plan on the grid, drive the robot there in the simulator."""
    world = load_world(name)
    grid = reachability(world).grid.inflate(PATH_CLEARANCE + 0.05)
    reached = 0
    for task in evaluation_tasks(world, 3, seed=0):
        sim = Simulator(dataclasses.replace(world, dynamic=()))  # the check is about the map
        sim.reset(task.start, np.random.default_rng(0))
        path = grid.shortest_path(task.start[:2], task.goal)
        if path is None:  # start or goal within the extra 5 cm margin of this check
            continue

        def check(s: Simulator) -> None:
            assert not s.collided and not s.blocked
            assert footprint_penetration(s.space, s.pose.x, s.pose.y, D_COLL, OBSTACLE_FILTER.mask) == 0.0

        reached += follow_path(sim, [*path, task.goal], check=check)
    assert reached >= 2
