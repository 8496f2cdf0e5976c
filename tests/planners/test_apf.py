"""APF: forces worked by hand, symmetry, and the command limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prsa_cli.planners.apf import apf_command, attractive_force, force_to_velocity, repulsive_force
from prsa_cli.planners.config import APFConfig

ANGLES = -math.radians(95) + (np.arange(190) + 0.5) * math.radians(1.0)  # the paper's LiDAR
RANGE_MAX = 8.0  # [m]


def test_attraction_is_quadratic_near_and_conic_far():
    cfg = APFConfig(k_att=0.6, d_att=1.0)
    np.testing.assert_allclose(attractive_force(0.5, 0.0, cfg), [0.3, 0.0])
    np.testing.assert_allclose(attractive_force(4.0, math.pi / 2, cfg), [0.0, 0.6], atol=1e-12)


def test_khatib_repulsion_of_one_beam_by_hand():
    cfg = APFConfig(k_rep=0.03, rho0=1.0)
    angles = np.array([-0.01, 0.0, 0.01])  # dalpha = 0.01 rad
    ranges = np.array([RANGE_MAX, 0.8, RANGE_MAX])  # one return straight ahead
    # clearance rho = 0.8 - 0.3 = 0.5 m: 0.03 * (1/0.5 - 1/1) / 0.5^2 * 0.01 = 0.0012 m/s, pointing back
    np.testing.assert_allclose(
        repulsive_force(ranges, angles, RANGE_MAX, 0.3, cfg), [-0.0012, 0.0], atol=1e-15
    )


def test_beams_beyond_the_influence_distance_push_nothing():
    ranges = np.full(190, 1.31)  # clearance 1.01 m > rho0 = 1 m
    np.testing.assert_array_equal(repulsive_force(ranges, ANGLES, RANGE_MAX, 0.3, APFConfig()), [0.0, 0.0])


def test_a_symmetric_corridor_pushes_only_backwards():
    ranges = np.where(np.abs(ANGLES) > math.radians(60), 0.9, RANGE_MAX)
    force = repulsive_force(ranges, ANGLES, RANGE_MAX, 0.3, APFConfig())
    assert force[1] == pytest.approx(0.0, abs=1e-12)


def test_a_wall_on_the_right_pushes_left():
    ranges = np.where(-math.radians(45) > ANGLES, 0.7, RANGE_MAX)
    force = repulsive_force(ranges, ANGLES, RANGE_MAX, 0.3, APFConfig())
    assert force[1] > 0.0


def test_force_to_velocity_turns_in_place_when_the_force_points_back():
    v, w = force_to_velocity(np.array([-1.0, 0.1]), 0.5, 0.8, APFConfig())
    assert v == 0.0 and w == pytest.approx(0.8)
    v, w = force_to_velocity(np.array([0.3, 0.0]), 0.5, 0.8, APFConfig())
    assert (v, w) == (pytest.approx(0.3), pytest.approx(0.0))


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
