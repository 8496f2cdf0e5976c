"""APF: forces worked by hand, symmetry, and the command limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prsa_cli.planners.apf import (
    apf_command,
    attractive_force,
    force_to_velocity,
    repulsive_force,
    scan_obstacles,
)
from prsa_cli.planners.config import APFConfig

ANGLES = -math.radians(95) + (np.arange(190) + 0.5) * math.radians(1.0)  # the paper's LiDAR
RANGE_MAX = 8.0  # [m]


def test_attraction_is_quadratic_near_and_conic_far():
    cfg = APFConfig(k_att=0.6, d_att=1.0)
    np.testing.assert_allclose(attractive_force(0.5, 0.0, cfg), [0.3, 0.0])
    np.testing.assert_allclose(attractive_force(4.0, math.pi / 2, cfg), [0.0, 0.6], atol=1e-12)


def test_khatib_repulsion_of_one_obstacle_by_hand():
    cfg = APFConfig(k_rep=0.01, rho0=1.0)
    angles = np.array([-0.01, 0.0, 0.01])
    ranges = np.array([RANGE_MAX, 0.8, RANGE_MAX])  # one return straight ahead
    # clearance rho = 0.8 - 0.3 = 0.5 m: 0.01 * (1/0.5 - 1/1) / 0.5^2 = 0.04 m/s, pointing back
    np.testing.assert_allclose(repulsive_force(ranges, angles, RANGE_MAX, 0.3, cfg), [-0.04, 0.0], atol=1e-15)


def test_scan_obstacles_split_at_gaps_and_range_jumps():
    ranges = np.array([8.0, 2.0, 1.9, 1.95, 8.0, 3.0, 3.1, 1.0, 1.05, 8.0])
    # obstacles: beams 1-3 (closest 2), beams 5-6 (closest 5), beams 7-8 (jump 3.1 -> 1.0; closest 7)
    assert scan_obstacles(ranges, RANGE_MAX, cluster_gap=0.3).tolist() == [2, 5, 7]
    assert scan_obstacles(np.full(5, RANGE_MAX), RANGE_MAX, 0.3).tolist() == []


def test_a_wall_pushes_once_from_its_closest_point():
    # a wall 0.8 m ahead, perpendicular to the heading: ranges 0.8 / cos(angle) within +-60 deg
    wall = np.where(np.abs(ANGLES) < math.radians(60), 0.8 / np.cos(ANGLES), RANGE_MAX)
    force = repulsive_force(wall, ANGLES, RANGE_MAX, 0.3, APFConfig(k_rep=0.01, rho0=1.0))
    closest = 0.8 / math.cos(math.radians(0.5))  # the two centre beams sit at +-0.5 deg
    rho = closest - 0.3
    expected = 0.01 * (1 / rho - 1) / rho**2
    assert force[0] == pytest.approx(-expected * math.cos(math.radians(0.5)))
    assert abs(force[1]) == pytest.approx(expected * math.sin(math.radians(0.5)))


def test_beams_beyond_the_influence_distance_push_nothing():
    ranges = np.full(190, 1.31)  # clearance 1.01 m > rho0 = 1 m
    cfg = APFConfig(rho0=1.0)
    np.testing.assert_array_equal(repulsive_force(ranges, ANGLES, RANGE_MAX, 0.3, cfg), [0.0, 0.0])


def test_a_centred_corridor_pushes_nothing_sideways():
    # walls 0.9 m to either side, parallel to the heading
    ranges = np.minimum(0.9 / np.abs(np.sin(ANGLES)), RANGE_MAX)
    force = repulsive_force(ranges, ANGLES, RANGE_MAX, 0.3, APFConfig())
    np.testing.assert_allclose(force, [0.0, 0.0], atol=1e-12)
    off_centre = np.minimum(np.where(ANGLES < 0, 0.7, 1.1) / np.abs(np.sin(ANGLES)), RANGE_MAX)
    assert repulsive_force(off_centre, ANGLES, RANGE_MAX, 0.3, APFConfig())[1] > 0.0  # pushed to the left


def test_a_wall_on_the_right_pushes_left():
    ranges = np.where(-math.radians(45) > ANGLES, 0.7, RANGE_MAX)
    force = repulsive_force(ranges, ANGLES, RANGE_MAX, 0.3, APFConfig())
    assert force[1] > 0.0


def test_force_to_velocity_turns_in_place_when_the_force_points_back():
    v, w = force_to_velocity(np.array([-1.0, 0.1]), 0.5, 0.8, APFConfig())
    assert v == 0.0 and w == pytest.approx(0.8)
    v, w = force_to_velocity(np.array([0.3, 0.0]), 0.5, 0.8, APFConfig())
    assert (v, w) == pytest.approx((0.3, 0.0))


@given(
    ranges=st.lists(st.floats(0.15, RANGE_MAX), min_size=190, max_size=190),
    d_goal=st.floats(0.0, 30.0),
    bearing=st.floats(-math.pi, math.pi),
    k_att=st.floats(0.01, 10.0),
    k_rep=st.floats(0.0, 10.0),
)
@settings(max_examples=200, deadline=None)
def test_commands_stay_within_the_robot_limits(ranges, d_goal, bearing, k_att, k_rep):
    cfg = APFConfig(k_att=k_att, k_rep=k_rep)
    v, w = apf_command(np.array(ranges), ANGLES, RANGE_MAX, d_goal, bearing, 0.3, 0.5, 0.8, cfg)
    assert 0.0 <= v <= 0.5 and -0.8 <= w <= 0.8
    assert math.isfinite(v) and math.isfinite(w)
