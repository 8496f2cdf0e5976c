"""Dynamic obstacles: closed-form ping-pong paths that reverse at walls and never leave the free space."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from prsa_cli.simulator.dynamics import CONTACT_MARGIN, PathError, compute_paths, positions_at
from prsa_cli.simulator.geometry import Box, Circle, DynamicObstacle, Pose, Segment, WorldSpec, translate
from prsa_cli.simulator.physics import STATIC_FILTER, overlaps, static_space
from prsa_cli.simulator.simulator import Simulator
from tests.simulator.conftest import random_world


def corridor(obs: DynamicObstacle, *extra: object) -> WorldSpec:
    return WorldSpec("corridor", (-5, -1, 5, 1), True, tuple(extra), (obs,))  # type: ignore[arg-type]


def test_direction_mode_reverses_at_the_walls() -> None:
    """A disc of r = 0.3 in a 10 m corridor moves x(t) = triangle wave between +-(5 - 0.3 - margin)."""
    sim = Simulator(corridor(DynamicObstacle(Circle((1.0, 0.0), 0.3), 0.4, direction=(1, 0))))
    sim.reset(Pose(-4.0, 0.5, 0.0), np.random.default_rng(0))
    end = 5 - 0.3 - CONTACT_MARGIN
    xs, vs = [], []
    for _ in range(1000):
        sim.step(0.0, 0.0)
        xs.append(sim.dynamic_positions[0, 0])
        vs.append(sim.dynamic_velocities[0, 0])
    xs_a = np.array(xs)
    t = 0.1 * np.arange(1, 1001)
    # hand-worked: start at 1 moving +, period 4 * end / v
    s = (1.0 + end + 0.4 * t) % (4 * end)
    ref = np.where(s <= 2 * end, s, 4 * end - s) - end
    np.testing.assert_allclose(xs_a, ref, atol=1e-12)
    assert xs_a.max() == pytest.approx(end, abs=0.05) and xs_a.min() == pytest.approx(-end, abs=0.05)
    assert set(np.sign(vs)) == {-1.0, 1.0}
    assert np.all(np.abs(vs) == pytest.approx(0.4))


def test_box_sweep_stops_exactly_at_contact_with_a_rotated_obstacle() -> None:
    wall = Box((3.0, 0.2), (0.4, 1.5), 0.5)
    obs = DynamicObstacle(Box((0.0, 0.0), (0.6, 0.4), 0.2), 0.3, direction=(1, 0))
    world = corridor(obs, wall)
    path = compute_paths(world)[0]
    (x0, _), (x1, _) = path.points
    half_x = 0.3 * math.cos(0.2) + 0.2 * math.sin(0.2)  # x half-extent of the rotated box
    assert x0 == pytest.approx(-5 + half_x + CONTACT_MARGIN, abs=1e-9)  # left wall
    space = static_space(world.static_shapes())
    stop = (x1, 0.0)
    assert not overlaps(space, obs.shape, stop, STATIC_FILTER)
    # one more margin and a bit forward would touch the rotated box: the sweep is tight
    assert overlaps(space, obs.shape, (x1 + CONTACT_MARGIN + 1e-3, 0.0), STATIC_FILTER)


def test_waypoint_mode_visits_the_waypoints_in_order_and_returns() -> None:
    obs = DynamicObstacle(Circle((-2.0, 0.0), 0.2), 0.5, waypoints=((0.0, 0.0), (0.0, 0.5), (2.0, 0.5)))
    sim = Simulator(WorldSpec("room", (-5, -5, 5, 5), True, (), (obs,)))
    # arc lengths: 2, 0.5, 2 -> at t = 4, 5, 9 s the centre is at the waypoints, back at the start at 18 s
    for t, where in [
        (0.0, (-2, 0)),
        (4.0, (0, 0)),
        (5.0, (0, 0.5)),
        (9.0, (2, 0.5)),
        (13.0, (0, 0.5)),
        (18.0, (-2, 0)),
        (22.0, (0, 0)),
    ]:
        np.testing.assert_allclose(sim.dynamic_positions_at(t)[0], where, atol=1e-12)


def test_waypoint_leg_through_a_wall_is_rejected() -> None:
    obs = DynamicObstacle(Circle((-2.0, 0.0), 0.2), 0.5, waypoints=((2.0, 0.0),))
    with pytest.raises(PathError, match="runs into"):
        compute_paths(WorldSpec("w", (-5, -5, 5, 5), True, (Segment((0, -2), (0, 2)),), (obs,)))
    inside = DynamicObstacle(Circle((0.0, 0.0), 0.3), 0.5, direction=(1, 0))
    with pytest.raises(PathError, match="overlaps"):
        compute_paths(WorldSpec("w", (-5, -5, 5, 5), True, (Box((0, 0), (1, 1)),), (inside,)))


def test_dynamic_speed_overrides_the_world() -> None:
    obs = DynamicObstacle(Circle((0.0, 0.0), 0.3), 0.3, direction=(1, 0))
    world = corridor(obs)
    for speed, dx in [(0.0, 0.0), (0.2, 0.4), (0.4, 0.8), (None, 0.6)]:
        sim = Simulator(world, dynamic_speed=speed)
        assert sim.dynamic_positions_at(2.0)[0, 0] == pytest.approx(dx)


@pytest.mark.parametrize("chunk", range(2))
def test_obstacles_never_leave_the_world_or_enter_static_shapes(chunk: int) -> None:
    """Random worlds, 100 instants each: every dynamic obstacle in bounds and clear of static shapes."""
    checked = 0
    rng = np.random.default_rng(chunk)
    for seed in range(2000 + 40 * chunk, 2040 + 40 * chunk):
        world = random_world(seed, n_dynamic=3)
        if not world.dynamic:
            continue
        sim = Simulator(world)
        space = static_space(world.static_shapes())
        x0, y0, x1, y1 = world.bounds
        for t in rng.uniform(0.0, 300.0, 100):
            pos = sim.dynamic_positions_at(float(t))
            for k, obs in enumerate(world.dynamic):
                c = (float(pos[k, 0]), float(pos[k, 1]))
                shape = translate(obs.shape, c)
                if isinstance(shape, Circle):
                    bb = (c[0] - shape.radius, c[1] - shape.radius, c[0] + shape.radius, c[1] + shape.radius)
                else:
                    vs = shape.vertices()
                    bb = (
                        min(v[0] for v in vs),
                        min(v[1] for v in vs),
                        max(v[0] for v in vs),
                        max(v[1] for v in vs),
                    )
                assert x0 - 1e-9 <= bb[0] and bb[2] <= x1 + 1e-9 and y0 - 1e-9 <= bb[1] and bb[3] <= y1 + 1e-9
                assert not overlaps(space, obs.shape, c, STATIC_FILTER), (seed, k, t)
                checked += 1
    assert checked > 5_000


def test_kernel_positions_match_the_reference_and_the_space_is_synced() -> None:
    for seed in range(3000, 3010):
        world = random_world(seed, n_dynamic=3)
        sim = Simulator(world)
        sim.reset(Pose(0, 0, 0), np.random.default_rng(0))
        for _ in range(137):
            sim.step(0.0, 0.0)
        ref, vel = positions_at(sim._dyn, sim._speed, sim.time)
        np.testing.assert_allclose(sim.dynamic_positions, ref, atol=1e-12)
        np.testing.assert_allclose(sim.dynamic_velocities, vel, atol=1e-12)
        bodies = [b for b in sim.space.bodies if b.body_type == pymunk.Body.KINEMATIC]
        assert len(bodies) == len(world.dynamic) + 1  # + the robot
        for k, body in enumerate(bodies[: len(world.dynamic)]):
            assert tuple(body.position) == pytest.approx(tuple(ref[k]))


def test_path_endpoints_keep_the_margin_in_random_worlds() -> None:
    """Each direction-mode path ends where moving on by CONTACT_MARGIN + at most 1 cm touches something.

    Sampled every 0.2 mm, because a corner can graze another shape and come free again.
    """
    tight = 0
    for seed in range(4000, 4040):
        world = random_world(seed, n_dynamic=3)
        space = static_space(world.static_shapes())
        for obs, path in zip(world.dynamic, compute_paths(world), strict=True):
            if obs.direction is None or len(path.points) < 2:
                continue
            ux, uy = obs.direction
            for end, sign in ((path.points[1], 1), (path.points[0], -1)):
                x0, y0, x1, y1 = world.bounds
                r = obs.shape.radius if isinstance(obs.shape, Circle) else math.hypot(*obs.shape.size) / 2
                touched = near_bounds = False
                for extra in np.arange(CONTACT_MARGIN, CONTACT_MARGIN + 0.01, 2e-4):
                    beyond = (end[0] + sign * ux * extra, end[1] + sign * uy * extra)
                    near_bounds |= not (x0 + r < beyond[0] < x1 - r and y0 + r < beyond[1] < y1 - r)
                    if overlaps(space, obs.shape, beyond, STATIC_FILTER):
                        touched = True
                        break
                assert touched or near_bounds
                tight += touched
    assert tight > 20
