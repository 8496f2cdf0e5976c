"""Observation strategies checked by hand on crafted scans (eqs. 2, 3, 8–12)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prsa_cli.env.observations import (
    ETA_PAPER,
    LN,
    PRSA,
    LNConfig,
    Observation,
    PRSAConfig,
    RecConfig,
    ScanSpec,
    bearing_weight,
    make_observation,
    pool_starts,
    prsa_weights,
)
from prsa_cli.errors import InputError

E1 = math.exp(-1.0)
FAR = 8.0  # [m] L_max of the paper's LiDAR


def alpha(i: int, n: int = 190, fov_deg: float = 190.0) -> float:
    """sin(β·θ_i) by hand: β = 180/φ_f, θ_i = (i + ½)·φ_f/n degrees."""
    return math.sin(math.radians(180.0 / fov_deg * (i + 0.5) * fov_deg / n))


def free_scan(n: int = 190) -> np.ndarray:
    return np.full(n, FAR)


def observe(
    obs: Observation,
    ranges: np.ndarray,
    d_goal: float = 3.0,
    phi_goal: float = 0.0,
    v: float = 0.0,
    w: float = 0.0,
) -> np.ndarray:
    return obs.observe(ranges, d_goal, phi_goal, v, w)


# ------------------------------------------------------------------------------ PRSA


def test_prsa_layout_is_the_papers_44_values():
    obs = make_observation("prsa")
    assert isinstance(obs, PRSA)
    assert (obs.scan_size, obs.size) == (38, 44)
    assert obs.layout == {
        "scan": slice(0, 38),
        "goal": slice(38, 40),
        "obstacle": slice(40, 42),
        "velocity": slice(42, 44),
    }
    assert obs.windows[0] == (0, 5) and obs.windows[-1] == (185, 190)


def test_prsa_obstacle_straight_ahead_at_1m_gives_sin90_e_minus_1_in_the_centre_sectors():
    # Straight ahead lies between beams 94 and 95 (centres at -0.5° and +0.5°), i.e.
    # between sectors 18 (beams 90-94) and 19 (beams 95-99).
    ranges = free_scan()
    ranges[94] = ranges[95] = 1.0
    z = observe(make_observation("prsa"), ranges)[:38]
    exact = alpha(94) * E1  # θ = 94.5°, β·θ = 89.53°
    assert z[18] == pytest.approx(exact, rel=1e-6)
    assert z[19] == pytest.approx(exact, rel=1e-6)
    # the beam centre is 0.5° off the axis: sin(89.53°) = 0.99997
    assert z[18] == pytest.approx(math.sin(math.pi / 2) * E1, abs=2e-5)
    # every other sector sees only free space at 8 m: at most e^-8
    others = np.delete(z, [18, 19])
    assert others.max() <= math.exp(-8.0) + 1e-9


@pytest.mark.parametrize("beam, sector", [(0, 0), (189, 37)])
def test_prsa_obstacle_at_1m_at_the_edge_of_the_field_of_view_is_nearly_harmless(beam, sector):
    ranges = free_scan()
    ranges[beam] = 1.0
    z = observe(make_observation("prsa"), ranges)[:38]
    expected = alpha(beam) * E1  # β·θ = 0.47° (or 179.53°): sin = 0.0083
    assert z[sector] == pytest.approx(expected, rel=1e-6)
    assert z[sector] < 0.01 * E1


def test_prsa_max_pools_the_threat_not_the_range():
    # Sector 0 has a near obstacle on its outer beam and a farther one further in:
    # the farther one weighs more, so it wins the max of eq. (10).
    ranges = free_scan()
    ranges[0] = 1.0
    ranges[4] = 1.5
    z = observe(make_observation("prsa"), ranges)
    h0 = alpha(0) * math.exp(-1.0)
    h4 = alpha(4) * math.exp(-1.5)
    assert h4 > h0
    assert z[0] == pytest.approx(h4, rel=1e-6)


def test_prsa_eta_is_the_base_of_the_distance_term():
    ranges = free_scan()
    ranges[94] = 2.0
    z = observe(make_observation({"kind": "prsa", "eta": 0.5}), ranges)
    assert z[18] == pytest.approx(alpha(94) * 0.5**2.0, rel=1e-6)


def test_prsa_weights_peak_ahead_and_are_symmetric():
    w = prsa_weights(190, 190.0)
    assert w.argmax() in (94, 95)
    np.testing.assert_allclose(w, w[::-1], atol=1e-15)
    assert w[0] == pytest.approx(alpha(0))


def test_bearing_weight_is_eq_9_in_the_robot_frame():
    fov = math.radians(190.0)
    assert bearing_weight(0.0, fov) == pytest.approx(1.0)
    assert bearing_weight(math.radians(47.5), fov) == pytest.approx(math.sin(math.radians(45.0)))
    assert bearing_weight(math.radians(-95.0), fov) == 0.0
    assert bearing_weight(math.pi, fov) == 0.0  # behind the robot: outside the field of view


def test_prsa_obstacle_state_is_the_nearest_scan_return():
    ranges = free_scan()
    ranges[10] = 0.9
    ranges[150] = 1.2
    obs = make_observation("prsa")
    z = observe(obs, ranges)
    bearing_10 = math.radians(-95.0 + 10.5)
    assert z[40] == pytest.approx(0.9 / 8.0, rel=1e-6)
    assert z[41] == pytest.approx(bearing_10 / math.pi, rel=1e-6)


# -------------------------------------------------------------------- LN, Rec, IPAPRec


def ramp() -> np.ndarray:
    return 0.2 + 0.04 * np.arange(190)  # increasing: each window's minimum is its first beam


def test_ln_is_the_window_minimum_over_l_max():
    z = observe(make_observation("ln"), ramp())
    expected = (0.2 + 0.04 * 5 * np.arange(38)) / 8.0
    assert z.shape == (42,)
    np.testing.assert_allclose(z[:38], expected, rtol=1e-6)


def test_rec_is_the_reciprocal_of_the_window_minimum_minus_j():
    ranges = free_scan()
    ranges[7] = 1.0  # sector 1
    z = observe(make_observation({"kind": "rec", "j": -0.5}), ranges)
    assert z[1] == pytest.approx(1.0 / (1.0 + 0.5), rel=1e-6)
    assert z[0] == pytest.approx(1.0 / (8.0 + 0.5), rel=1e-6)


def test_ipaprec_supplies_the_pooled_ranges_in_metres():
    z = observe(make_observation("ipaprec"), ramp())
    np.testing.assert_allclose(z[:38], 0.2 + 0.04 * 5 * np.arange(38), rtol=1e-6)


def test_raw_is_every_range_over_l_max():
    obs = make_observation("raw")
    z = observe(obs, ramp())
    assert obs.size == 194
    np.testing.assert_allclose(z[:190], ramp() / 8.0, rtol=1e-6)


def test_only_prsa_carries_the_obstacle_state_by_default_and_it_can_be_switched():
    assert "obstacle" not in make_observation("rec").layout
    assert make_observation({"kind": "rec", "obstacle_state": True}).size == 44
    assert make_observation({"kind": "prsa", "obstacle_state": False}).size == 42


# ----------------------------------------------------------------- goal and velocity


def test_goal_and_velocity_normalisation():
    obs = make_observation("ln")
    z = obs.observe(free_scan(), 4.0, math.pi / 2, 0.25, -0.8)
    np.testing.assert_allclose(z[38:], [0.4, 0.5, 0.5, -1.0], rtol=1e-6)
    z = obs.observe(free_scan(), 25.0, -math.pi, 0.5, 0.4)
    np.testing.assert_allclose(z[38:], [1.0, -1.0, 1.0, 0.5], rtol=1e-6)  # d_g clipped at 10 m


# ---------------------------------------------------------------------------- pooling


def test_pool_starts_split_into_equal_angles():
    assert pool_starts(190, 38).tolist() == list(range(0, 190, 5))
    assert pool_starts(8, 8).tolist() == list(range(8))
    # 730 beams (SLAMTEC S1) into 38 sectors: windows of 19 or 20 beams, mirror-symmetric
    starts = pool_starts(730, 38)
    sizes = np.diff([*starts.tolist(), 730])
    assert set(sizes.tolist()) == {19, 20}
    assert sizes.tolist() == sizes[::-1].tolist()
    assert sizes.sum() == 730


def test_other_beam_counts_keep_k_and_let_m_follow():
    assert make_observation("prsa", ScanSpec(n_beams=730)).scan_size == 146
    obs = make_observation("ln", ScanSpec(n_beams=191))  # k = 5 does not divide 191
    assert isinstance(obs, LN)
    sizes = {b - a for a, b in obs.windows}
    assert obs.scan_size == 39 and sizes == {4, 5}


def test_sectors_fixes_the_output_size_for_another_lidar():
    obs = make_observation({"kind": "prsa", "sectors": 38}, ScanSpec(n_beams=730))
    assert obs.size == 44
    ranges = free_scan(730)
    ranges[364] = ranges[365] = 1.0  # straight ahead, between the two middle beams
    z = observe(obs, ranges)
    assert z[18] == pytest.approx(E1, rel=1e-4) and z[19] == pytest.approx(E1, rel=1e-4)


def test_the_papers_8_beam_example_pools_nothing_with_k_1():
    obs = make_observation({"kind": "prsa", "k": 1}, ScanSpec(n_beams=8))
    assert obs.scan_size == 8
    ranges = np.array([8.0, 8.0, 8.0, 2.0, 8.0, 8.0, 8.0, 8.0])
    z = observe(obs, ranges)
    # beam 3 of 8 over 190°: θ = 83.125°, β·θ = 78.75°
    assert z[3] == pytest.approx(math.sin(math.radians(78.75)) * math.exp(-2.0), rel=1e-6)
    assert alpha(3, n=8) == pytest.approx(math.sin(math.radians(78.75)))


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "config, field, words",
    [
        ({"kind": "prsa", "eta": 1.0}, "observation.eta", "less than 1"),
        ({"kind": "prsa", "eta": 0.0}, "observation.eta", "greater than 0"),
        ({"kind": "ln", "k": 0}, "observation.k", "greater than or equal to 1"),
        ({"kind": "rec", "j": 0.15}, "observation.j", "< L_min=0.15"),
        ({"kind": "ln", "k": 7, "strict_pooling": True}, "observation.k", "does not divide the beam count"),
        ({"kind": "prsa", "sectors": 400}, "observation.sectors", "more beams than the LiDAR has"),
        ({"kind": "prsa", "k": 5, "sectors": 38}, "observation", "not both"),
        ({"kind": "ln", "goal_distance_max": -1.0}, "observation.goal_distance_max", "greater than 0"),
        ({"kind": "prsa", "window": 5}, "observation.window", "accepts"),
        ({"kind": "polar"}, "observation.kind", "one of ipaprec, ln, prsa, raw, rec"),
        ("lidar", "observation", "one of ipaprec, ln, prsa, raw, rec"),
    ],
)
def test_bad_observation_configs_name_the_field_and_the_allowed_range(config, field, words):
    with pytest.raises(InputError) as exc:
        make_observation(config)
    assert f"'{field}'" in exc.value.message
    assert words in exc.value.message


def test_strict_pooling_accepts_a_dividing_window():
    assert make_observation({"kind": "ln", "k": 10, "strict_pooling": True}).scan_size == 19


def test_configs_are_frozen_and_forbid_extras():
    cfg = PRSAConfig()
    with pytest.raises(ValueError):
        cfg.eta = 0.5  # type: ignore[misc]
    assert cfg.eta == ETA_PAPER and cfg.k == 5
    assert make_observation(RecConfig(j=-1.0)).config == RecConfig(j=-1.0)
    assert make_observation(LNConfig(sectors=19)).scan_size == 19


# ----------------------------------------------------------------------- space bounds


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(["raw", "ln", "rec", "ipaprec", "prsa"]),
    seed=st.integers(0, 2**32 - 1),
    d_goal=st.floats(0.0, 100.0),
    phi_goal=st.floats(-math.pi, math.pi),
    v=st.floats(0.0, 0.5),
    w=st.floats(-0.8, 0.8),
)
def test_every_observation_lies_in_its_space(kind, seed, d_goal, phi_goal, v, w):
    obs = make_observation(kind)
    ranges = np.random.default_rng(seed).uniform(0.15, 8.0, 190)
    ranges[seed % 190] = 0.15  # hit both clip limits
    ranges[(seed // 190) % 190] = 8.0
    z = obs.observe(ranges, d_goal, phi_goal, v, w)
    space = obs.space()
    assert z.dtype == np.float32 and z.shape == space.shape
    assert space.contains(z)


# ------------------------------------------------------------------ compiled = numpy


@pytest.mark.parametrize(
    "config, n_beams",
    [
        ("raw", 190),
        ("ln", 190),
        ({"kind": "rec", "j": -0.3}, 190),
        ("ipaprec", 190),
        ("prsa", 190),
        ({"kind": "prsa", "sectors": 38}, 730),
        ({"kind": "ln", "obstacle_state": True}, 191),
    ],
)
def test_the_compiled_observation_equals_the_numpy_reference(config, n_beams):
    lidar = ScanSpec(n_beams=n_beams)
    fast = make_observation(config, lidar, backend="numba")
    reference = make_observation(config, lidar, backend="numpy")
    assert (fast.backend, reference.backend) == ("numba", "numpy")
    rng = np.random.default_rng(n_beams)
    for _ in range(20):
        ranges = rng.uniform(0.15, 8.0, n_beams)
        args = (
            rng.uniform(0, 15),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(0, 0.5),
            rng.uniform(-0.8, 0.8),
        )
        np.testing.assert_allclose(fast.observe(ranges, *args), reference.observe(ranges, *args), rtol=2e-7)
