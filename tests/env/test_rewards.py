"""Reward terms checked on crafted states (eqs. 14–19), with the numbers worked by hand."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prsa_cli.env.rewards import (
    R1,
    R1Config,
    R2Config,
    RewardInput,
    make_reward,
    nearest_threat,
    orientation_term,
    proximity_penalty,
    risk_weight,
)
from prsa_cli.errors import InputError

FOV = math.radians(190.0)


def step(d_prev=5.0, d=4.95, phi_goal=0.0, d_min=2.0, phi_min=0.0, outcome="running") -> RewardInput:
    return RewardInput(outcome, d_prev, d, phi_goal, d_min, phi_min)


# ----------------------------------------------------------------------------- terms


def test_rho_has_three_branches():
    # D_risk = 0.6 m, D_safe = 1.0 m
    assert risk_weight(0.4, 0.6, 1.0) == 1.0  # d_o <= D_risk
    assert risk_weight(0.6, 0.6, 1.0) == 1.0
    assert risk_weight(0.8, 0.6, 1.0) == pytest.approx(0.5)  # (0.8 − 1.0)/(0.6 − 1.0)
    assert risk_weight(0.9, 0.6, 1.0) == pytest.approx(0.25)
    assert risk_weight(1.0, 0.6, 1.0) == 0.0  # d_o >= D_safe
    assert risk_weight(3.0, 0.6, 1.0) == 0.0


def test_proximity_penalty_only_inside_kappa_o():
    assert proximity_penalty(0.5, -2.0, 0.6, 0.6) == pytest.approx(-0.2)  # −2·(0.6 − 0.5)
    assert proximity_penalty(0.35, -2.0, 0.6, 0.6) == pytest.approx(-0.5)
    assert proximity_penalty(0.6, -2.0, 0.6, 0.6) == pytest.approx(0.0)
    assert proximity_penalty(0.61, -2.0, 0.6, 0.6) == 0.0
    assert proximity_penalty(0.5, -2.0, 0.8, 0.55) == pytest.approx(-0.6)  # κ3 > κ_o: a step at κ_o


def test_orientation_term():
    assert orientation_term(0.0, 0.5, 1.0) == pytest.approx(0.0)
    assert orientation_term(math.pi, 0.5, 1.0) == pytest.approx(-1.0)
    assert orientation_term(-math.pi / 2, 0.5, 1.0) == pytest.approx(math.cos(math.pi / 4) - 1.0)


def test_nearest_threat_is_eq_8_for_the_nearest_obstacle():
    assert nearest_threat(1.0, 0.0, math.exp(-1), FOV) == pytest.approx(math.exp(-1))
    assert nearest_threat(1.0, math.radians(47.5), math.exp(-1), FOV) == pytest.approx(
        math.sin(math.radians(45.0)) * math.exp(-1)
    )
    assert nearest_threat(0.4, math.radians(94.9), math.exp(-1), FOV) < 0.002  # at the edge
    assert nearest_threat(0.4, math.pi, math.exp(-1), FOV) == 0.0  # behind


# ------------------------------------------------------------------------------- R1


def test_r1_in_the_transition_band():
    # d_min = 0.8 m straight ahead: ρ = 0.5; goal 60° to the left; 5 cm progress.
    total, parts = make_reward("r1")(step(d_prev=5.0, d=4.95, phi_goal=math.pi / 3, d_min=0.8))
    h_orient = math.cos(math.pi / 6) - 1.0  # −0.133975
    h_risk = math.exp(-0.8)  # 0.449329
    assert parts["close"] == pytest.approx(30.0 * 0.05)  # κ1 = 30 /m
    assert parts["penalty"] == 0.0  # 0.8 > κ_o = 0.6
    assert parts["rho"] == pytest.approx(0.5)
    assert parts["adaptive"] == pytest.approx(0.5 * h_orient - 0.5 * h_risk)  # −0.291652
    assert total == pytest.approx(1.5 - 0.291652, abs=1e-6)
    assert type(total) is float


def test_r1_in_the_safe_zone_rewards_heading_only():
    total, parts = make_reward("r1")(step(d_prev=3.0, d=3.0, phi_goal=math.pi, d_min=1.5))
    assert parts["rho"] == 0.0
    assert parts["adaptive"] == pytest.approx(-1.0)  # cos(π/2) − 1
    assert total == pytest.approx(-1.0)


def test_r1_in_the_risk_zone_rewards_risk_reduction_only():
    total, parts = make_reward("r1")(step(d_prev=3.0, d=2.98, phi_goal=math.pi, d_min=0.5, phi_min=0.0))
    assert parts["rho"] == 1.0
    assert parts["adaptive"] == pytest.approx(-math.exp(-0.5))  # heading ignored
    assert parts["penalty"] == pytest.approx(-0.1)  # −1·(0.6 − 0.5)
    assert total == pytest.approx(30.0 * 0.02 - 0.1 - math.exp(-0.5))


def test_terminal_rewards_replace_the_dense_terms():
    reward = make_reward("r1")
    total, parts = reward(step(outcome="success"))
    assert total == 100.0 and parts["success"] == 100.0
    assert all(v == 0.0 for k, v in parts.items() if k != "success")
    total, parts = reward(step(outcome="collision", d_min=0.3))
    assert total == -100.0 and parts["collision"] == -100.0


def test_lost_step_earns_the_dense_reward():
    reward = make_reward("r1")
    assert reward(step(outcome="lost")) == reward(step(outcome="running"))


def test_components_have_a_fixed_schema_and_the_terms_sum_to_the_total():
    for name in ("r1", "r2", "r3", "sacsp"):
        reward = make_reward(name)
        for outcome in ("running", "success", "collision", "lost"):
            total, parts = reward(step(outcome=outcome, d_min=0.7, phi_goal=0.3))
            assert tuple(parts) == reward.components
            assert total == pytest.approx(sum(parts[k] for k in ("success", "collision", *reward.terms)))


# ----------------------------------------------------------------------- R2, R3, SAC-SP


def test_r2_uses_a_fixed_weight_whatever_the_distance():
    for d_min in (0.4, 0.8, 3.0):
        _, parts = make_reward({"kind": "r2", "weight": 0.25})(step(phi_goal=0.0, d_min=d_min))
        assert parts["rho"] == 0.25
        assert parts["adaptive"] == pytest.approx(0.75 * 0.0 - 0.25 * math.exp(-d_min))
    assert R2Config().weight == 0.5


def test_r3_is_distance_only():
    total, parts = make_reward("r3")(step(d_prev=2.0, d=2.04, d_min=0.4, phi_goal=3.0))
    assert total == pytest.approx(-30.0 * 0.04)  # κ1 = 30 /m, 4 cm away from the goal
    assert set(parts) == {"success", "collision", "close"}


def test_sacsp_compound_reward():
    total, parts = make_reward("sacsp")(step(d_prev=2.0, d=1.97, phi_goal=math.pi / 3, d_min=0.5))
    assert parts["close"] == pytest.approx(0.9)  # κ1 = 30 /m · 3 cm
    assert parts["heading"] == pytest.approx(0.05)  # 0.1·cos 60°
    assert parts["obstacle"] == pytest.approx(-0.5)  # −1·(1 − 0.5/1.0)
    assert parts["step"] == -0.1
    assert total == pytest.approx(0.35)


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "config, field, words",
    [
        ({"kind": "r1", "d_risk": 1.0, "d_safe": 1.0}, "reward", "d_risk=1.0 must be < d_safe=1.0"),
        ({"kind": "r1", "d_risk": -0.1}, "reward.d_risk", "greater than 0"),
        ({"kind": "r1", "kappa_o": 0.8, "kappa3": 0.6}, "reward", "(0, kappa3=0.6]"),
        ({"kind": "r1", "kappa_o": 0.0}, "reward.kappa_o", "greater than 0"),
        ({"kind": "r2", "weight": 1.5}, "reward.weight", "less than or equal to 1"),
        ({"kind": "r1", "eta": 1.0}, "reward.eta", "less than 1"),
        ({"kind": "r1", "r_collision": 5.0}, "reward.r_collision", "less than 0"),
        ({"kind": "r3", "kappa2": -1.0}, "reward.kappa2", "accepts"),
        ("r4", "reward", "one of r1, r2, r3, sacsp"),
    ],
)
def test_bad_reward_configs_name_the_field_and_the_allowed_range(config, field, words):
    with pytest.raises(InputError) as exc:
        make_reward(config)
    assert f"'{field}'" in exc.value.message
    assert words in exc.value.message


def test_configs_pass_through_and_keep_their_values():
    reward = make_reward(R1Config(d_risk=0.5, d_safe=1.5))
    assert isinstance(reward, R1)
    assert reward.rho(1.0) == pytest.approx(0.5)


@settings(max_examples=200, deadline=None)
@given(
    d_min=st.floats(0.35, 8.0),
    phi_goal=st.floats(-math.pi, math.pi),
    phi_min=st.floats(-math.pi, math.pi),
)
def test_r1_defaults_never_make_crashing_pay(d_min, phi_goal, phi_min):
    # Without progress the dense reward stays >= −1 per step, so with γ = 0.99 waiting
    # forever is worth >= −1/(1 − γ) = −100 = r_collision: a crash never ends a bad
    # episode more cheaply (docs/env.md, reward constants).
    total, _ = make_reward("r1")(step(d_prev=3.0, d=3.0, phi_goal=phi_goal, d_min=d_min, phi_min=phi_min))
    assert total >= -1.0
