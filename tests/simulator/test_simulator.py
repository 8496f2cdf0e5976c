"""Simulator: collision and contact against pymunk footprint queries, determinism, resets."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk
import pytest

from prsa_cli.simulator.catalog import load_world
from prsa_cli.simulator.geometry import Box, Pose, Segment, WorldSpec
from prsa_cli.simulator.lidar import LidarConfig
from prsa_cli.simulator.physics import OBSTACLE_FILTER, STATIC_FILTER
from prsa_cli.simulator.robot import RobotConfig
from prsa_cli.simulator.simulator import D_COLL, Simulator
from prsa_cli.simulator.tasks import evaluation_tasks


def footprint_penetration(space: pymunk.Space, x: float, y: float, radius: float, mask: int) -> float:
    """Deepest penetration [m] (>= 0) of a disc footprint into the shapes ``mask`` selects (pymunk)."""
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    body.position = (x, y)
    probe = pymunk.Circle(body, radius)
    probe.filter = pymunk.ShapeFilter(categories=pymunk.ShapeFilter.ALL_CATEGORIES(), mask=mask)
    depth = 0.0
    for hit in space.shape_query(probe):
        for p in hit.contact_point_set.points:
            depth = max(depth, -p.distance)
    return depth


def test_driving_into_a_wall_stops_at_contact_and_reports_collision() -> None:
    world = WorldSpec("box", (-3, -3, 3, 3), True, (Box((1.5, 0.0), (0.4, 2.0), 0.3),))
    sim = Simulator(world)
    sim.reset(Pose(-1.0, 0.0, 0.0), np.random.default_rng(0))
    first_collision = None
    for i in range(200):
        sim.step(0.5, 0.0)
        depth = footprint_penetration(sim.space, sim.pose.x, sim.pose.y, sim.robot.radius, STATIC_FILTER.mask)
        assert depth < 1e-6  # the footprint never enters the obstacle
        if sim.collided and first_collision is None:
            first_collision = i
            # collided exactly when pymunk finds an obstacle within D_COLL
            assert footprint_penetration(sim.space, *sim.pose[:2], D_COLL, OBSTACLE_FILTER.mask) > 0
            assert sim.nearest_distance <= D_COLL
    assert first_collision is not None
    assert sim.blocked and sim.v == 0.0
    assert sim.nearest_distance == pytest.approx(sim.robot.radius, abs=1e-6)
    # turning away frees the robot
    sim.step(0.0, 0.8)
    for _ in range(40):
        sim.step(0.0, 0.8)
    sim.step(0.5, 0.0)
    assert not sim.blocked and sim.v == 0.5


def test_no_tunnelling_through_a_thin_wall_with_a_long_control_period() -> None:
    world = WorldSpec("thin", (-5, -5, 5, 5), False, (Segment((0.0, -2.0), (0.0, 2.0)),))
    sim = Simulator(world, dt=3.0)  # 1.5 m per step: would jump over the wall
    sim.reset(Pose(-0.8, 0.0, 0.0), np.random.default_rng(0))
    sim.step(0.5, 0.0)
    assert sim.blocked and sim.pose.x == pytest.approx(-0.3, abs=1e-6)
    assert sim.collided


def test_collision_flag_agrees_with_a_pymunk_footprint_query_on_random_poses() -> None:
    world = load_world("senv2")
    sim = Simulator(world)
    sim.reset(Pose(0, 0, 0), np.random.default_rng(0))
    rng = np.random.default_rng(11)
    both = {True: 0, False: 0}
    for _ in range(400):
        pose = (rng.uniform(-4, 4), rng.uniform(-7.5, 7.5), rng.uniform(-math.pi, math.pi))
        sim.teleport(pose, 0.0)
        if abs(sim.nearest_distance - D_COLL) < 1e-6:
            continue
        hit = footprint_penetration(sim.space, pose[0], pose[1], D_COLL, OBSTACLE_FILTER.mask) > 0
        assert sim.collided == hit
        both[hit] += 1
    assert min(both.values()) > 30


def _rollout(seed: int, world: str = "denv0") -> tuple[np.ndarray, np.ndarray]:
    w = load_world(world)
    sim = Simulator(w, lidar=LidarConfig(noise_std=0.02, dropout=0.05), robot=RobotConfig(accel_lin=2.0))
    sim.reset(evaluation_tasks(w, 1)[0].start, np.random.default_rng(seed))
    rng = np.random.default_rng(99)
    poses, scans = [], []
    for _ in range(300):
        sim.step(float(rng.uniform(0, 0.5)), float(rng.uniform(-0.8, 0.8)))
        poses.append((*sim.pose, sim.nearest_distance, sim.nearest_bearing, *sim.dynamic_positions.ravel()))
        scans.append(sim.ranges)
    return np.array(poses), np.array(scans)


def test_same_seed_gives_bit_identical_trajectories_and_scans() -> None:
    p1, s1 = _rollout(5)
    p2, s2 = _rollout(5)
    p3, s3 = _rollout(6)
    assert p1.tobytes() == p2.tobytes() and s1.tobytes() == s2.tobytes()
    assert s1.tobytes() != s3.tobytes()
    assert np.array_equal(p1, p3)  # the sensor noise stream does not steer the robot


def test_numba_and_numpy_backends_agree_step_by_step() -> None:
    w = load_world("denv0")
    a, b = Simulator(w), Simulator(w, backend="numpy")
    start = evaluation_tasks(w, 1)[0].start
    a.reset(start, np.random.default_rng(0))
    b.reset(start, np.random.default_rng(0))
    for k in range(200):
        v, wc = 0.4, 0.6 * math.sin(0.05 * k)
        a.step(v, wc)
        b.step(v, wc)
        np.testing.assert_allclose(a.ranges, b.ranges, atol=1e-9)
        assert a.nearest_distance == pytest.approx(b.nearest_distance, abs=1e-9)
        assert a.pose == pytest.approx(b.pose, abs=1e-9)


def test_reset_builds_a_fresh_space_and_checks_its_arguments() -> None:
    sim = Simulator(load_world("train"))
    sim.reset(Pose(-4, -4, 0), np.random.default_rng(0))
    first = sim.space
    assert sim.space is first  # same episode, same space
    sim.step(0.3, 0.0)
    sim.reset(Pose(-4, -4, 0), np.random.default_rng(0))
    assert sim.space is not first and sim.time == 0.0 and sim.trajectory.shape == (1, 2)
    r0 = sim.ranges
    sim.step(0.3, 0.0)
    assert sim.ranges is not r0  # a fresh array per step: callers may keep it
    with pytest.raises(ValueError):
        sim.reset(Pose(float("nan"), 0, 0), np.random.default_rng(0))
    with pytest.raises(TypeError):
        sim.reset(Pose(0, 0, 0), 42)  # type: ignore[arg-type]
    with pytest.raises(RuntimeError):
        Simulator(load_world("train")).step(0.1, 0.0)
    with pytest.raises(ValueError):
        Simulator(load_world("train"), dt=0.0)


def test_kernels_compile_in_memory_when_the_numba_cache_is_unavailable(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """numba refuses cache=True without a writable cache directory; the kernels must still compile."""
    import numba

    from prsa_cli.simulator._kernels import _jit

    real = numba.njit

    def njit(*args: Any, cache: bool = False, **kw: Any) -> Any:
        if cache:
            raise RuntimeError("cannot cache function 'f': no locator available for file '/ro/f.py'")
        return real(*args, **kw)

    monkeypatch.setattr(numba, "njit", njit)
    with pytest.warns(RuntimeWarning, match="numba cache unavailable"):
        f: Callable[[int], int] = _jit(lambda x: 2 * x + 1)
    assert f(20) == 41
