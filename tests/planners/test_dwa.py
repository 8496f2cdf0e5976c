"""DWA: the dynamic window, the limits (property-based), the critics on crafted costmaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prsa_cli.planners.config import DWAConfig
from prsa_cli.planners.costmap import Costmap, GridGeometry, make_costmap
from prsa_cli.planners.dwa import (
    OscillationFlags,
    dwa_step,
    local_plan,
    prune_plan,
    velocity_samples,
    wavefront_distance,
)

DT = 0.1  # [s]


def test_dynamic_window_by_hand():
    cfg = DWAConfig()
    samples = velocity_samples(0.2, 0.0, DT, cfg)
    vs, ws = np.unique(samples[:, 0]), np.unique(samples[:, 1])
    # v in [0.2 - 0.25, 0.2 + 0.25] clipped to [0, 0.5] -> [0, 0.45]; w in [-0.32, 0.32] (+ 0 inserted)
    assert vs.min() == pytest.approx(0.0) and vs.max() == pytest.approx(0.45) and len(vs) == 20
    assert ws.min() == pytest.approx(-0.32) and ws.max() == pytest.approx(0.32)
    assert len(ws) == 41 and 0.0 in ws
    # (v, w) slower than both min_trans_vel (0.05) and min_rot_vel (0.2) are dropped
    slow = (np.abs(samples[:, 0]) < 0.05 - 1e-4) & (np.abs(samples[:, 1]) < 0.2 - 1e-4)
    assert not slow.any()
    assert len(samples) < 20 * 41


limits = st.builds(
    DWAConfig,
    max_vel_x=st.floats(0.05, 1.0),
    max_vel_theta=st.floats(0.1, 2.0),
    acc_lim_x=st.floats(0.1, 10.0),
    acc_lim_theta=st.floats(0.1, 10.0),
    vx_samples=st.integers(1, 25),
    vth_samples=st.integers(1, 45),
    min_trans_vel=st.floats(0.0, 0.1),
    min_rot_vel=st.floats(0.0, 0.4),
)


@given(cfg=limits, v=st.floats(-2.0, 2.0), w=st.floats(-3.0, 3.0))
@settings(max_examples=300, deadline=None)
def test_samples_never_leave_the_limits(cfg, v, w):
    samples = velocity_samples(v, w, DT, cfg)
    if len(samples):
        assert samples[:, 0].min() >= cfg.min_vel_x - 1e-12
        assert samples[:, 0].max() <= cfg.max_vel_x + 1e-12
        assert np.abs(samples[:, 1]).max() <= cfg.max_vel_theta + 1e-12


def _free_costmap(n: int = 80, res: float = 0.05, center=(0.0, 0.0)) -> Costmap:
    geo = GridGeometry(res, (center[0] - n * res / 2, center[1] - n * res / 2), (n, n))
    return make_costmap(np.zeros((n, n), dtype=bool), geo, 0.35, 0.8, 5.0)


def _costmap_with(occupied_fn, n: int = 80, res: float = 0.05) -> Costmap:
    geo = GridGeometry(res, (-n * res / 2, -n * res / 2), (n, n))
    rows, cols = np.indices((n, n))
    xs, ys = geo.origin[0] + (cols + 0.5) * res, geo.origin[1] + (rows + 0.5) * res
    return make_costmap(occupied_fn(xs, ys), geo, 0.35, 0.8, 5.0)


def _line(start, end, n=60) -> np.ndarray:
    return np.linspace(start, end, n)


@given(
    x=st.floats(-0.5, 0.5),
    y=st.floats(-0.5, 0.5),
    th=st.floats(-math.pi, math.pi),
    v=st.floats(-1.0, 1.5),
    w=st.floats(-2.0, 2.0),
    goal_angle=st.floats(-math.pi, math.pi),
    wall=st.floats(0.4, 1.9),
)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_dwa_commands_stay_within_the_robot_limits(x, y, th, v, w, goal_angle, wall):
    costmap = _costmap_with(lambda xs, ys: xs > wall)
    plan = _line((x, y), (x + 1.8 * math.cos(goal_angle), y + 1.8 * math.sin(goal_angle)))
    result = dwa_step((x, y, th), (v, w), plan, costmap, DWAConfig(), DT, OscillationFlags(0.05, 0.2))
    assert 0.0 <= result.v <= 0.5
    assert -0.8 <= result.w <= 0.8
    if not result.valid:
        assert (result.v, result.w) == (0.0, 0.0)


def test_follows_a_straight_path_ahead():
    plan = _line((0.0, 0.0), (1.9, 0.0))
    result = dwa_step((0.0, 0.0, 0.0), (0.5, 0.0), plan, _free_costmap(), DWAConfig(), DT)
    assert result.valid
    assert result.v == pytest.approx(0.5)
    assert result.w == pytest.approx(0.0, abs=1e-9)


def test_turns_towards_a_path_on_the_left():
    plan = _line((0.0, 0.0), (0.0, 1.9))
    result = dwa_step((0.0, 0.0, 0.0), (0.0, 0.0), plan, _free_costmap(), DWAConfig(), DT)
    assert result.valid and result.w > 0.2


def test_rejects_every_trajectory_into_a_wall_and_stops_in_front_of_it():
    # wall 0.5 m ahead: at 0.5 m/s for 1.7 s every forward arc would hit its inscribed zone
    costmap = _costmap_with(lambda xs, ys: xs > 0.5)
    plan = _line((0.0, 0.0), (1.9, 0.0))
    result = dwa_step((0.0, 0.0, 0.0), (0.5, 0.0), plan, costmap, DWAConfig(), DT)
    v_w = result.samples[result.costs >= 0]
    # any valid sample must be one whose arc keeps the robot centre out of the inscribed cells
    for v, w in v_w:
        for k in range(1, 18):
            t = k * 0.1
            px = v / w * math.sin(w * t) if abs(w) > 1e-9 else v * t
            assert px < 0.5 - 0.35 + 0.05
    assert (result.costs[np.isclose(result.samples[:, 1], 0.0) & (result.samples[:, 0] > 0.2)] < 0).all()


def test_wavefront_distance_by_hand():
    cost = np.zeros((3, 5), dtype=np.uint8)
    cost[1, 2] = 254
    geo = GridGeometry(1.0, (0.0, 0.0), cost.shape)
    dist = wavefront_distance(Costmap(geo, cost, np.zeros(cost.shape)), np.array([[1, 0]]))
    size = 15.0
    expected = np.array([[1, 2, 3, 4, 5], [0, 1, size, 5, 6], [1, 2, 3, 4, 5]], dtype=float)
    np.testing.assert_array_equal(dist, expected)
    enclosed = np.zeros((3, 3), dtype=np.uint8)
    enclosed[1, :] = 254
    d2 = wavefront_distance(
        Costmap(GridGeometry(1.0, (0, 0), (3, 3)), enclosed, np.zeros((3, 3))), np.array([[0, 0]])
    )
    assert (d2[2] == 10.0).all()  # rows * cols + 1: unreachable


def test_prune_and_local_plan():
    path = _line((0.0, 0.0), (5.0, 0.0), n=51)  # 0.1 m apart
    pruned = prune_plan(path, (2.0, 0.3), prune_distance=1.0)
    assert pruned is not None and pruned[0][0] == pytest.approx(1.1)
    assert prune_plan(path, (2.0, 3.0), 1.0) is None
    local = local_plan(pruned, (2.0, 0.3), radius=2.0)
    assert np.all(np.hypot(local[:, 0] - 2.0, local[:, 1] - 0.3) <= 2.0)
    assert local[-1][0] == pytest.approx(3.9)


def test_oscillation_flags_latch_after_a_rotation_flip_and_release_after_moving():
    flags = OscillationFlags(reset_dist=0.05, reset_angle=0.2)
    flags.update((0.0, 0.0, 0.0), 0.0, 0.3, min_trans_vel=0.05)
    assert flags.rot_only == 0
    flags.update((0.0, 0.0, 0.03), 0.0, -0.3, min_trans_vel=0.05)
    assert flags.rot_only == -1  # turned left, then right: only right turns now
    flags.update((0.0, 0.0, 0.0), 0.0, -0.3, min_trans_vel=0.05)
    assert flags.rot_only == -1
    flags.update((0.1, 0.0, 0.0), 0.3, 0.0, min_trans_vel=0.05)  # moved 0.1 m > 0.05 m
    assert flags.rot_only == 0


def test_a_latched_flag_rejects_the_opposite_turn():
    flags = OscillationFlags(0.05, 0.2)
    flags.rot_only = 1
    plan = _line((0.0, 0.0), (0.0, -1.9))  # the path is to the right...
    result = dwa_step((0.0, 0.0, 0.0), (0.0, 0.0), plan, _free_costmap(), DWAConfig(), DT, flags)
    assert (result.costs[result.samples[:, 1] < 0] == -5.0).all()  # ...but right turns are latched out
    assert result.w >= 0.0
