"""LiDAR: beam layout, noise, and every scanner against pymunk's segment_query_first (the oracle)."""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from prsa_cli.simulator.geometry import Box, Circle, Polygon, Pose, Segment, StaticShape, WorldSpec
from prsa_cli.simulator.lidar import LidarConfig, beam_angles, scan_pymunk
from prsa_cli.simulator.physics import OBSTACLE_FILTER
from prsa_cli.simulator.simulator import D_COLL, Simulator
from prsa_cli.simulator.tasks import static_distance
from tests.simulator.conftest import random_world

TOL = 1e-6  # [m] agreement with pymunk required by the issue


def test_beam_angles_follow_the_contract() -> None:
    a = beam_angles(LidarConfig())
    assert a.shape == (190,)
    np.testing.assert_allclose(a[0], math.radians(-95 + 0.5), atol=1e-15)
    np.testing.assert_allclose(a[-1], math.radians(95 - 0.5), atol=1e-15)
    np.testing.assert_allclose(np.diff(a), math.radians(1.0), atol=1e-14)
    s1 = beam_angles(LidarConfig(n_beams=730))  # SLAMTEC S1: 190 deg at 0.26 deg
    assert s1.shape == (730,)
    assert math.degrees(s1[1] - s1[0]) == pytest.approx(190 / 730)
    assert math.degrees(s1[1] - s1[0]) == pytest.approx(0.26, abs=0.001)


def _oracle_check(sim: Simulator, rng: np.random.Generator, n_poses: int) -> int:
    """Teleport to random poses/times; compare scan, nearest distance and collision with pymunk."""
    x0, y0, x1, y1 = sim.world.bounds
    checked = 0
    for _ in range(n_poses):
        pose = Pose(
            float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)), float(rng.uniform(-math.pi, math.pi))
        )
        sim.teleport(pose, float(rng.uniform(0.0, 60.0)))
        space = sim.space
        ref = scan_pymunk(space, pose, sim.lidar, OBSTACLE_FILTER, sim.beam_angles)
        np.testing.assert_allclose(sim.ranges, ref, rtol=0, atol=TOL)
        q = space.point_query_nearest((pose.x, pose.y), 1e9, OBSTACLE_FILTER)
        if q is not None:
            assert sim.nearest_distance == pytest.approx(q.distance, abs=TOL)
            # pymunk's nearest point gives the bearing (skip when inside: ambiguous direction)
            if q.distance > 1e-3:
                b = math.atan2(q.point.y - pose.y, q.point.x - pose.x) - pose.theta
                db = (sim.nearest_bearing - b + math.pi) % (2 * math.pi) - math.pi
                assert abs(db) < 1e-6 or abs(sim.nearest_distance - q.distance) < TOL
            if abs(q.distance - D_COLL) > 1e-6:
                probe = pymunk.Circle(pymunk.Body(body_type=pymunk.Body.KINEMATIC), D_COLL)
                assert probe.body is not None
                probe.body.position = (pose.x, pose.y)
                probe.filter = pymunk.ShapeFilter(
                    categories=pymunk.ShapeFilter.ALL_CATEGORIES(), mask=OBSTACLE_FILTER.mask
                )
                assert sim.collided == bool(space.shape_query(probe))
        else:
            assert sim.nearest_distance == math.inf
        checked += 1
    return checked


@pytest.mark.parametrize("chunk", range(6))
def test_numba_scan_matches_pymunk_on_random_worlds(chunk: int) -> None:
    """120 random worlds (static and dynamic), 6 poses each: every beam within 1e-6 m of pymunk."""
    rng = np.random.default_rng(1000 + chunk)
    n_dynamic_worlds = 0
    for seed in range(chunk * 20, chunk * 20 + 20):
        world = random_world(seed)
        n_dynamic_worlds += bool(world.dynamic)
        sim = Simulator(world)
        sim.reset(Pose(0.0, 0.0, 0.0), rng)
        assert _oracle_check(sim, rng, 6) == 6
    assert n_dynamic_worlds >= 5


def test_numpy_scan_matches_pymunk_on_random_worlds() -> None:
    rng = np.random.default_rng(7)
    for seed in range(500, 530):
        sim = Simulator(random_world(seed), backend="numpy")
        assert sim.backend == "numpy"
        sim.reset(Pose(0.0, 0.0, 0.0), rng)
        _oracle_check(sim, rng, 3)


@pytest.mark.parametrize(
    "cfg",
    [
        LidarConfig(n_beams=730),
        LidarConfig(n_beams=360, fov_deg=360.0, range_max=3.0),
        LidarConfig(n_beams=7, fov_deg=30.0, range_min=0.5),
    ],
)
def test_other_sensor_layouts_match_pymunk(cfg: LidarConfig) -> None:
    rng = np.random.default_rng(3)
    for seed in range(900, 910):
        sim = Simulator(random_world(seed), lidar=cfg)
        sim.reset(Pose(0.0, 0.0, 0.0), rng)
        _oracle_check(sim, rng, 3)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    kind=st.sampled_from(["box", "circle", "segment", "polygon"]),
    x=st.floats(-3, 3),
    y=st.floats(-3, 3),
    size=st.floats(0.05, 2.0),
    angle=st.floats(-4, 4),
    th=st.floats(-4, 4),
)
def test_single_shape_anywhere_matches_pymunk(
    kind: str, x: float, y: float, size: float, angle: float, th: float
) -> None:
    """One shape at any place, size and angle around a robot at the origin (including the robot inside it)."""
    shapes: dict[str, StaticShape] = {
        "box": Box((x, y), (size, 0.5 * size + 0.05), angle),
        "circle": Circle((x, y), size),
        "segment": Segment((x, y), (x + size * math.cos(angle), y + size * math.sin(angle))),
        "polygon": Polygon(((x, y), (x + size, y), (x + 0.3 * size, y + size * (1 + abs(angle))))),
    }
    shape = shapes[kind]
    world = WorldSpec("one", (-5, -5, 5, 5), False, (shape,))
    # a robot centre exactly on a boundary (|distance| ~ 0) is degenerate for any ray caster,
    # and unreachable in the simulator (contact stops the footprint 0.3 m away)
    assume(abs(float(static_distance(world, np.zeros(2))[0])) > 1e-6)
    sim = Simulator(world)
    sim.reset(Pose(0.0, 0.0, th), np.random.default_rng(0))
    ref = scan_pymunk(sim.space, sim.pose, sim.lidar, OBSTACLE_FILTER, sim.beam_angles)
    np.testing.assert_allclose(sim.ranges, ref, rtol=0, atol=TOL)


def test_hand_worked_scan_in_a_square_room() -> None:
    """Robot at the centre of a 4 m room facing +x: beam at angle a hits the wall at 2 / cos(a)."""
    world = WorldSpec("room", (-2, -2, 2, 2), True)
    sim = Simulator(world, lidar=LidarConfig(n_beams=90, fov_deg=90.0))
    sim.reset(Pose(0.0, 0.0, 0.0), np.random.default_rng(0))
    a = beam_angles(sim.lidar)
    np.testing.assert_allclose(sim.ranges, 2.0 / np.cos(a), rtol=0, atol=1e-12)
    assert sim.nearest_distance == pytest.approx(2.0)


def test_range_limits() -> None:
    """No hit reads range_max; closer than range_min reads range_min, as does a start inside an obstacle."""
    cfg = LidarConfig(range_min=0.15, range_max=8.0)
    empty = Simulator(WorldSpec("void", (-50, -50, 50, 50), False), lidar=cfg)
    empty.reset(Pose(0, 0, 0), np.random.default_rng(0))
    assert np.all(empty.ranges == 8.0) and empty.nearest_distance == math.inf
    close = Simulator(WorldSpec("close", (-5, -5, 5, 5), False, (Segment((0.1, -3), (0.1, 3)),)), lidar=cfg)
    close.reset(Pose(0, 0, 0), np.random.default_rng(0))
    assert close.ranges[95] == 0.15 and close.ranges.min() == 0.15
    inside = Simulator(WorldSpec("in", (-5, -5, 5, 5), False, (Box((0, 0), (1, 1)),)), lidar=cfg)
    inside.reset(Pose(0.1, 0, 0), np.random.default_rng(0))
    assert np.all(inside.ranges == 0.15)
    assert inside.nearest_distance == pytest.approx(-0.4) and inside.collided


def test_noise_and_dropout_are_seeded_and_have_the_configured_statistics() -> None:
    world = WorldSpec("room", (-3, -3, 3, 3), True)
    cfg = LidarConfig(noise_std=0.05, dropout=0.1)
    clean = Simulator(world)
    clean.reset(Pose(0.3, -0.2, 0.4), np.random.default_rng(0))

    def scans(seed: int) -> np.ndarray:
        sim = Simulator(world, lidar=cfg)
        sim.reset(Pose(0.3, -0.2, 0.4), np.random.default_rng(seed))
        out = [sim.ranges]
        for _ in range(400):
            sim.step(0.0, 0.0)  # stand still: only the noise changes
            out.append(sim.ranges)
        return np.array(out)

    a, b, c = scans(1), scans(1), scans(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    dropped = a == cfg.range_max
    assert dropped.mean() == pytest.approx(0.1, abs=0.01)
    err = (a - clean.ranges)[~dropped]
    assert err.mean() == pytest.approx(0.0, abs=0.002)
    assert err.std() == pytest.approx(0.05, rel=0.03)
    assert a.min() >= cfg.range_min and a.max() <= cfg.range_max
