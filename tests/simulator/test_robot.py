"""Robot kinematics against an independent numerical integration of the unicycle ODE."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prsa_cli.simulator.geometry import Pose, WorldSpec
from prsa_cli.simulator.robot import RobotConfig, integrate_unicycle, limit_command
from prsa_cli.simulator.simulator import Simulator


def rk4_unicycle(pose: Pose, v: float, w: float, dt: float, n: int = 1000) -> Pose:
    """Reference: classic RK4 on x' = v cos th, y' = v sin th, th' = w."""

    def f(s: np.ndarray) -> np.ndarray:
        return np.array([v * math.cos(s[2]), v * math.sin(s[2]), w])

    s = np.array(pose, dtype=float)
    h = dt / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Pose(float(s[0]), float(s[1]), float(s[2]))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(
    x=st.floats(-10, 10),
    y=st.floats(-10, 10),
    th=st.floats(-math.pi, math.pi),
    v=st.floats(-0.5, 0.5),
    w=st.floats(-0.8, 0.8),
    dt=st.floats(0.01, 2.0),
)
def test_closed_form_matches_numerical_integration(
    x: float, y: float, th: float, v: float, w: float, dt: float
) -> None:
    got = integrate_unicycle(Pose(x, y, th), v, w, dt)
    ref = rk4_unicycle(Pose(x, y, th), v, w, dt)
    assert got.x == pytest.approx(ref.x, abs=1e-9)
    assert got.y == pytest.approx(ref.y, abs=1e-9)
    dth = (got.theta - ref.theta + math.pi) % (2 * math.pi) - math.pi
    assert abs(dth) < 1e-9
    assert -math.pi < got.theta <= math.pi


def test_hand_worked_cases() -> None:
    # straight line
    assert integrate_unicycle(Pose(1, 2, math.pi / 2), 0.5, 0.0, 2.0) == pytest.approx(
        Pose(1, 3, math.pi / 2)
    )
    # quarter circle of radius v / w = 1 from the origin facing +x ends at (1, 1) facing +y
    p = integrate_unicycle(Pose(0, 0, 0), 0.5, 0.5, math.pi)
    assert p == pytest.approx(Pose(1.0, 1.0, math.pi / 2), abs=1e-12)
    # a full circle returns to the start
    p = integrate_unicycle(Pose(3, -1, 0.3), 0.4, 0.8, 2 * math.pi / 0.8)
    assert (p.x, p.y) == pytest.approx((3, -1), abs=1e-12)
    # w -> 0 is continuous (an arc of radius 5e6 m is a line to 1e-13 m over 0.5 m)
    for w in (1e-7, 1e-6, 1e-5):
        a = integrate_unicycle(Pose(0, 0, 0.7), 0.5, w, 1.0)
        b = integrate_unicycle(Pose(0, 0, 0.7), 0.5, 0.0, 1.0)
        ref = rk4_unicycle(Pose(0, 0, 0.7), 0.5, w, 1.0, n=20)
        assert (a.x, a.y) == pytest.approx((ref.x, ref.y), abs=1e-13)
        assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=0.5 * 0.5 * w + 1e-13)


def test_command_limits() -> None:
    cfg = RobotConfig()
    assert limit_command(2.0, -3.0, 0, 0, cfg, 0.1) == (0.5, -0.8)
    assert limit_command(-1.0, 0.3, 0, 0, cfg, 0.1) == (0.0, 0.3)
    assert limit_command(float("nan"), 0.3, 0.2, 0.1, cfg, 0.1) == (0.0, 0.0)
    acc = RobotConfig(accel_lin=1.0, accel_ang=2.0)
    v, w = limit_command(0.5, 0.8, 0.0, 0.0, acc, 0.1)
    assert (v, w) == pytest.approx((0.1, 0.2))
    v, w = limit_command(0.0, -0.8, 0.45, 0.1, acc, 0.1)
    assert (v, w) == pytest.approx((0.35, -0.1))
    with pytest.raises(ValueError):
        RobotConfig(v_min=1.0, v_max=0.5)
    with pytest.raises(ValueError):
        RobotConfig(radius=float("nan"))


def test_simulator_integrates_like_the_closed_form_and_applies_limits() -> None:
    sim = Simulator(WorldSpec("void", (-100, -100, 100, 100), False), dt=0.1)
    sim.reset(Pose(0.5, -0.5, 1.0), np.random.default_rng(0))
    ref = Pose(0.5, -0.5, 1.0)
    rng = np.random.default_rng(5)
    for _ in range(500):
        v_cmd, w_cmd = rng.uniform(-1, 1), rng.uniform(-2, 2)
        sim.step(v_cmd, w_cmd)
        v, w = min(max(v_cmd, 0.0), 0.5), min(max(w_cmd, -0.8), 0.8)
        assert (sim.v, sim.w) == (v, w)
        ref = rk4_unicycle(ref, v, w, 0.1, n=50)
    assert sim.pose.x == pytest.approx(ref.x, abs=1e-8)
    assert sim.pose.y == pytest.approx(ref.y, abs=1e-8)
    assert sim.time == pytest.approx(50.0)
    assert sim.trajectory.shape == (501, 2)
