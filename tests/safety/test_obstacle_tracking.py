"""Moving obstacles from the scan alone: the tracker against hand-made scans and against the
simulator's own obstacle velocities, and the shield's conflict test against its reference."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar, cast

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prsa_cli.env.nav_env import MaplessNavEnv
from prsa_cli.safety import SafetyShield, shield_for
from prsa_cli.safety.obstacle_tracking import MovingObstacleTracker, MovingPoints, TrackerConfig

if TYPE_CHECKING:
    from numba.core.dispatcher import Dispatcher

FOV = math.radians(190.0)
ANGLES = np.linspace(-FOV / 2, FOV / 2, 190)

F = TypeVar("F", bound=Callable[..., object])


def py_func(kernel: F) -> F:
    """The Python function behind a numba kernel (``_jit`` types its result as the function)."""
    return cast("Dispatcher[F]", kernel).py_func


def _disc_scan(centre: tuple[float, float], radius: float, far: float = 8.0) -> np.ndarray:
    """Ranges of a disc (robot frame) seen from the origin, worked out per beam."""
    cx, cy = centre
    ranges = np.full(len(ANGLES), far)
    for i, a in enumerate(ANGLES):
        ux, uy = math.cos(a), math.sin(a)
        b = ux * cx + uy * cy
        disc = b * b - (cx * cx + cy * cy - radius * radius)
        if disc >= 0 and b - math.sqrt(disc) > 0:
            ranges[i] = b - math.sqrt(disc)
    return ranges


def _tracker() -> MovingObstacleTracker:
    return MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES))


def test_an_object_coming_at_the_robot_is_tracked_at_its_speed() -> None:
    tracker = _tracker()
    seen = MovingPoints.none()
    for k in range(8):  # 0.4 m/s straight at the standing robot, scans every 0.1 s
        seen = tracker.update(_disc_scan((3.0 - 0.04 * k, 0.5), 0.3), (0.0, 0.0, 0.0), 0.1 * k)
    assert len(seen.points) > 0
    # the centroid of the visible arc shifts a little as the disc comes closer: within 0.1 m/s
    assert math.dist(seen.velocities.mean(axis=0), (-0.4, 0.0)) < 0.1


def test_the_robots_own_motion_is_not_read_as_an_obstacles() -> None:
    tracker = _tracker()
    for k in range(8):  # the robot drives at 0.5 m/s towards a standing pillar at x = 3 m
        x = 0.05 * k
        seen = tracker.update(_disc_scan((3.0 - x, 0.2), 0.3), (x, 0.0, 0.0), 0.1 * k)
        assert len(seen.points) == 0


def test_an_object_moving_away_or_a_wall_is_not_closing_in() -> None:
    tracker = _tracker()
    for k in range(6):
        seen = tracker.update(_disc_scan((2.0 + 0.04 * k, 0.0), 0.3), (0.0, 0.0, 0.0), 0.1 * k)
    assert len(seen.points) == 0
    wall = _tracker()
    for k in range(6):  # a wall 2 m ahead "moving" closer: wider than 1.2 m, so never tracked
        d = 2.0 - 0.04 * k
        ranges = np.clip(d / np.maximum(np.cos(ANGLES), 1e-6), 0.0, 8.0)
        seen = wall.update(ranges, (0.0, 0.0, 0.0), 0.1 * k)
    assert len(seen.points) == 0


def test_an_object_that_leaves_the_field_of_view_is_remembered() -> None:
    tracker = _tracker()
    for k in range(6):  # closing in from the front left
        tracker.update(_disc_scan((1.5 - 0.04 * k, 1.5), 0.2), (0.0, 0.0, 0.0), 0.1 * k)
    # the robot turns 150 degrees to the right: the object is now behind it, out of sight
    seen = tracker.update(np.full(len(ANGLES), 8.0), (0.0, 0.0, -math.radians(150.0)), 0.6)
    assert len(seen.points) > 0
    memory = TrackerConfig().memory
    later = tracker.update(np.full(len(ANGLES), 8.0), (0.0, 0.0, -math.radians(150.0)), 0.6 + memory)
    assert len(later.points) == 0  # forgotten after the memory (seen last at 0.5 s)


def _cut_by_the_edge(config: TrackerConfig) -> tuple[MovingObstacleTracker, MovingPoints, np.ndarray]:
    """A disc (0.3 m) closing in at 0.4 m/s on a bearing of -75°: wholly in view at 1.5 m, cut
    by the field's right edge (-95°) from about 0.8 m on. Returns the tracker, its last output
    and the last scan."""
    tracker = MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES), config)
    unit = np.array([math.cos(math.radians(-75.0)), math.sin(math.radians(-75.0))])
    seen, ranges = MovingPoints.none(), np.zeros(0)
    for k in range(20):
        ranges = _disc_scan(tuple((1.5 - 0.04 * k) * unit), 0.3)
        seen = tracker.update(ranges, (0.0, 0.0, 0.0), 0.1 * k)
    assert ranges[0] < 8.0  # the disc reaches the edge beam: seen only in part
    return tracker, seen, ranges


def test_an_object_cut_by_the_edge_of_the_field_is_continued_beyond_it() -> None:
    extent, spacing = 0.6, 0.05
    _, seen, ranges = _cut_by_the_edge(TrackerConfig(edge_extent=extent, edge_spacing=spacing))
    bearings = np.arctan2(seen.points[:, 1], seen.points[:, 0])
    beyond = bearings < ANGLES[0]  # outside the field, on the right
    phantoms = seen.points[beyond]
    assert len(phantoms) == math.ceil(extent / spacing)  # 12 points over 0.6 m of arc
    r = np.hypot(phantoms[:, 0], phantoms[:, 1])
    np.testing.assert_allclose(r, ranges[0])  # at the edge beam's range
    arc = r[0] * (bearings[beyond].max() - bearings[beyond].min())
    assert arc == pytest.approx(extent, rel=1e-9)
    # they move with the object (≈ 0.4 m/s towards the robot, along the -75° bearing)
    visible_velocity = seen.velocities[~beyond][0]
    np.testing.assert_allclose(seen.velocities[beyond], np.broadcast_to(visible_velocity, phantoms.shape))
    towards_robot = -0.4 * np.array([math.cos(math.radians(-75.0)), math.sin(math.radians(-75.0))])
    assert math.dist(visible_velocity, towards_robot) < 0.1
    _, without, _ = _cut_by_the_edge(TrackerConfig(edge_extent=0.0))
    assert not (np.arctan2(without.points[:, 1], without.points[:, 0]) < ANGLES[0]).any()
    assert len(without.points) == int((~beyond).sum())  # the visible points are the same either way


def test_a_standing_object_at_the_edge_gets_no_phantoms() -> None:
    tracker = _tracker()
    centre = (0.9 * math.cos(math.radians(-85.0)), 0.9 * math.sin(math.radians(-85.0)))
    for k in range(6):  # a pillar cut by the field's edge, the robot standing
        seen = tracker.update(_disc_scan(centre, 0.3), (0.0, 0.0, 0.0), 0.1 * k)
        assert len(seen.points) == 0


def test_the_ghost_of_an_object_cut_by_the_edge_keeps_its_phantoms() -> None:
    config = TrackerConfig(edge_extent=0.6, edge_spacing=0.05)
    tracker, seen, _ = _cut_by_the_edge(config)
    # the robot turns 120 degrees to the left: the object is now behind it, out of sight
    ghost = tracker.update(np.full(len(ANGLES), 8.0), (0.0, 0.0, math.radians(120.0)), 2.0)
    assert len(ghost.points) == len(seen.points)  # its last view and the 12 phantoms


def _track_a_standing_robot(config: TrackerConfig) -> tuple[list[float], int, int]:
    """denv0 at 0.4 m/s, the robot standing for 400 steps: per point handed to the shield, the
    distance of its velocity from its obstacle's true one; and, of the scan points on obstacles
    closing in at min_speed or more (within 2 cm of a disc's outline), how many there were and
    how many the tracker handed over."""
    env = MaplessNavEnv("denv0", dynamic_speed=0.4, seed=0)
    env.reset(seed=3)
    shield = shield_for(env, None, config)
    assert shield.tracker is not None
    errors: list[float] = []
    due = handed = 0
    history: list[np.ndarray] = []  # the obstacles' true velocities, step by step
    radii = [getattr(o.shape, "radius", None) for o in env.sim.world.dynamic]
    for _ in range(400):
        sim = env.sim
        history.append(sim.dynamic_velocities.copy())
        seen = shield.tracker.update(sim.ranges, (*sim.pose,), sim.time)
        x, y, yaw = sim.pose
        c, s = math.cos(yaw), math.sin(yaw)
        for p, v in zip(seen.points, seen.velocities, strict=True):
            world = (x + c * p[0] - s * p[1], y + s * p[0] + c * p[1])
            j = int(np.argmin(np.hypot(*(sim.dynamic_positions - world).T)))
            truth = sim.dynamic_velocities[j]
            if len(history) < 6 or any(not np.allclose(h[j], truth) for h in history[-6:]):
                continue  # it turned within the last 0.5 s: the smoothed estimate lags, as designed
            truth_robot = (c * truth[0] + s * truth[1], -s * truth[0] + c * truth[1])
            errors.append(math.dist(v, truth_robot))
        given = {(float(p[0]), float(p[1])) for p in seen.points}
        for i, r in enumerate(sim.ranges):
            local = (float(r * shield.cos[i]), float(r * shield.sin[i]))
            world_point = np.array([x + c * local[0] - s * local[1], y + s * local[0] + c * local[1]])
            gaps = np.hypot(*(sim.dynamic_positions - world_point).T)
            j = int(np.argmin(gaps))
            truth = sim.dynamic_velocities[j]
            towards = float(truth @ (np.array([x, y]) - sim.dynamic_positions[j]))
            radius = radii[j]
            on_disc = radius is not None and gaps[j] <= radius + 0.02
            if on_disc and towards >= 0.0 and np.hypot(*truth) >= config.min_speed and len(history) >= 6:
                due += 1
                handed += local in given
        _, _, terminated, truncated, _ = env.step(np.array([-1.0, 0.0], dtype=np.float32))  # it stands still
        if terminated or truncated:  # hit by an obstacle (it does not dodge), or out of time: again
            env.reset(seed=len(history))
            shield.reset()
            history.clear()
    return errors, due, handed


@pytest.mark.slow
def test_tracked_velocities_match_the_simulators() -> None:
    errors, due, handed = _track_a_standing_robot(TrackerConfig())
    assert len(errors) > 30
    # measured: median 0.015, 90th percentile 0.096 m/s per point, for obstacles moving at 0.4 m/s
    # (a disc seen whole is measured by its circle's centre, exact in a noise-free scan; one cut by
    # the field's edge by matching its arc, which from a few points is off by up to 0.1 m/s)
    assert float(np.median(errors)) < 0.03 and float(np.quantile(errors, 0.9)) < 0.15
    # and more of what closes in is handed over, cut-off views too: measured 69 % of the points on
    # the discs, against 45 % with centroids (which give a cut-off view no velocity)
    _, due_before, handed_before = _track_a_standing_robot(TrackerConfig(match_residual=0.0))
    assert due == due_before > 100
    assert handed / due > 0.6 and handed_before / due < 0.5


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    v=st.floats(0.0, 0.5),
    w=st.floats(-0.8, 0.8),
)
def test_the_compiled_conflict_search_agrees_with_the_reference(seed: int, v: float, w: float) -> None:
    rng = np.random.default_rng(seed)
    shield = SafetyShield(n_beams=190, fov_deg=190.0, v_min=0.0, v_max=0.5, w_max=0.8, dt=0.1)
    points = rng.uniform(-2.0, 3.0, size=(20, 2))
    moving = MovingPoints(points, rng.uniform(-0.6, 0.6, size=(20, 2)))
    ok = np.ones(len(shield.candidates), dtype=np.bool_)
    ok[::3] = False
    fast = shield._conflict_times(ok, moving)
    for i in range(len(shield.candidates)):
        expected = (
            shield.time_to_conflict(float(shield.candidates[i, 0]), float(shield.candidates[i, 1]), moving)
            if ok[i]
            else -math.inf
        )
        assert fast[i] == pytest.approx(expected)


def test_a_command_into_an_oncoming_object_is_replaced() -> None:
    shield = SafetyShield(n_beams=190, fov_deg=190.0, v_min=0.0, v_max=0.5, w_max=0.8, dt=0.1)
    out = None
    for k in range(6):  # an object 2.5 m ahead coming at 0.4 m/s: full speed ahead meets it in ~2 s
        out = shield.filter(_disc_scan((2.5 - 0.04 * k, 0.0), 0.3), 0.5, 0.0, pose=(0.0, 0.0, 0.0))
    assert out is not None and out.intervened and out.moving_points > 0
    assert (out.v, out.w) != (0.5, 0.0)
    static = SafetyShield(n_beams=190, fov_deg=190.0, v_min=0.0, v_max=0.5, w_max=0.8, dt=0.1)
    plain = static.filter(_disc_scan((2.3, 0.0), 0.3), 0.5, 0.0)  # no pose: static points only
    assert not plain.intervened


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 10_000), x=st.floats(-5, 5), y=st.floats(-5, 5), yaw=st.floats(-3.2, 3.2))
def test_the_compiled_clustering_agrees_with_numpy(seed: int, x: float, y: float, yaw: float) -> None:
    from prsa_cli.safety._kernels import cluster_kernel
    from prsa_cli.safety.obstacle_tracking import TrackerConfig
    from prsa_cli.safety.scan_clusters import cluster_spans, partial_views, scan_clusters, shape_fits

    rng = np.random.default_rng(seed)
    ranges = np.repeat(rng.uniform(0.2, 6.0, size=19), 10) + rng.normal(0, 0.03, size=190)  # steps: clusters
    cos, sin = np.cos(ANGLES), np.sin(ANGLES)
    local = np.stack([ranges * cos, ranges * sin], axis=1)
    c, s = math.cos(yaw), math.sin(yaw)
    world = local @ np.array([[c, s], [-s, c]]) + (x, y)
    cfg = TrackerConfig()
    clusters, centroids, partial = scan_clusters(ranges, (x, y, yaw), cfg, cos, sin)
    expected = cluster_spans(ranges, local, cfg)
    assert clusters == expected
    np.testing.assert_allclose(
        centroids, np.array([world[a:b].mean(axis=0) for a, b in expected]).reshape(-1, 2)
    )
    np.testing.assert_array_equal(partial, partial_views(ranges, expected))
    n = len(ranges)
    starts, ends = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    out_c, out_p = np.empty((n, 2)), np.empty(n, dtype=np.bool_)
    out_f, out_ok = np.empty((n, 2)), np.empty(n, dtype=np.bool_)
    out_l, out_s = np.empty((n, 2)), np.empty(n, dtype=np.bool_)
    count = cluster_kernel(
        ranges, cos, sin, np.array([x, y, yaw]), cfg.reach, cfg.cluster_gap, cfg.max_extent,
        starts, ends, out_c, out_p, cfg.fit_radius, cfg.fit_residual, out_f, out_ok,
        cfg.line_width, out_l, out_s,
    )  # fmt: skip
    assert [(int(a), int(b)) for a, b in zip(starts[:count], ends[:count], strict=True)] == expected
    np.testing.assert_allclose(out_c[:count], centroids, atol=1e-12)
    np.testing.assert_array_equal(out_p[:count], partial)
    fits, fit_ok, normals, straight = shape_fits(ranges, (x, y, yaw), cfg, cos, sin, clusters, centroids)
    np.testing.assert_array_equal(out_ok[:count], fit_ok)
    np.testing.assert_allclose(out_f[:count], fits, atol=1e-12)
    np.testing.assert_array_equal(out_s[:count], straight)
    np.testing.assert_allclose(out_l[:count], normals, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("speed", [0.2, 0.4])
def test_the_compiled_shield_decides_as_its_numpy_reference(speed: float) -> None:
    """Closed loop in denv0: the compiled shield (tracker included) drives; the numpy reference,
    fed the same scans and poses, must make the same decision and track the same points."""
    env = MaplessNavEnv("denv0", dynamic_speed=speed, seed=1)
    env.reset(seed=5)
    fast, slow = shield_for(env), shield_for(env)
    slow.compiled = False
    assert slow.tracker is not None
    slow.tracker.compiled = False
    rng = np.random.default_rng(0)
    moving_steps = interventions = 0
    for _ in range(1500):
        sim = env.sim
        pose = (float(sim.pose[0]), float(sim.pose[1]), float(sim.pose[2]))
        v, w = 0.5, float(rng.uniform(-0.4, 0.4))
        a = fast.filter(sim.ranges, v, w, pose=pose, time=sim.time)
        b = slow.filter(sim.ranges, v, w, pose=pose, time=sim.time)
        assert (a.v, a.w, a.intervened, a.moving_points) == (b.v, b.w, b.intervened, b.moving_points)
        assert fast.tracker is not None
        # to the bit: a circle's centre is exact in a noise-free scan, so a speed can land on min_speed
        np.testing.assert_array_equal(fast.tracker._velocities, slow.tracker._velocities)
        moving_steps += a.moving_points > 0
        interventions += a.intervened
        action = np.array([2.0 * a.v / 0.5 - 1.0, a.w / 0.8], dtype=np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
            fast.reset()
            slow.reset()
    # measured: 188 and 179 steps with tracked points, 1386 interventions, of 1500
    assert moving_steps > 100 and interventions > 500  # the comparison covered both paths


@pytest.mark.parametrize("compiled", [True, False])
def test_an_object_cut_by_the_edge_of_the_field_keeps_its_velocity(compiled: bool) -> None:
    """At bearing 86°, a 0.3 m disc is whole at 3 m (80°–92°) and cut by the field's edge (95°)
    from about 1.9 m on: its cut-off view gives no measurement, but its track keeps the velocity
    measured before, so it still counts as closing in (it came from the side in denv0 D2)."""
    tracker = MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES), compiled=compiled)
    bearing = math.radians(86.0)
    unit = np.array([math.cos(bearing), math.sin(bearing)])
    seen = MovingPoints.none()
    for k in range(36):  # 3.0 m to 1.6 m at 0.4 m/s
        distance = 3.0 - 0.04 * k
        seen = tracker.update(_disc_scan(tuple(distance * unit), 0.3), (0.0, 0.0, 0.0), 0.1 * k)
    last = _disc_scan(tuple(1.6 * unit), 0.3)
    assert last[-1] < 8.0  # the disc reaches the last beam: the view is cut
    assert len(seen.points) > 0
    assert np.allclose(seen.velocities.mean(axis=0), -0.4 * unit, atol=0.08)


def test_the_circle_fit_finds_a_discs_centre_and_refuses_what_is_no_circle() -> None:
    from prsa_cli.safety._kernels import circle_fit, cluster_moments

    cos, sin = np.cos(ANGLES), np.sin(ANGLES)
    pose = np.array([1.0, -2.0, 0.3])  # the robot away from the origin, turned: the fit is in odometry
    c, s = math.cos(0.3), math.sin(0.3)

    def fit(ranges: np.ndarray, residual: float = 0.02) -> tuple[float, float, bool]:
        (a,) = np.flatnonzero(np.diff(np.concatenate([[False], ranges < 8.0])) > 0)[:1]
        b = a + int((ranges[a:] < 8.0).argmin()) if (ranges[a:] >= 8.0).any() else len(ranges)
        lx, ly = ranges[a:b] * cos[a:b], ranges[a:b] * sin[a:b]
        cx = float(np.mean(pose[0] + c * lx - s * ly))
        cy = float(np.mean(pose[1] + s * lx + c * ly))
        moments = cluster_moments(ranges, cos, sin, pose, c, s, int(a), int(b), cx, cy)
        return circle_fit(ranges, cos, sin, pose, c, s, int(a), int(b), cx, cy, moments, 0.6, residual)

    local = (1.2, 0.4)  # a 0.3 m disc, robot frame
    fx, fy, ok = fit(_disc_scan(local, 0.3))
    expected = (pose[0] + c * local[0] - s * local[1], pose[1] + s * local[0] + c * local[1])
    assert ok and math.dist((fx, fy), expected) < 1e-9
    assert not fit(_disc_scan((2.0, 0.0), 0.7))[2]  # a circle larger than fit_radius
    assert not fit(_disc_scan(local, 0.3), residual=0.0)[2]  # 0: no fit
    face = np.full(len(ANGLES), 8.0)  # a straight face 1.5 m ahead, 0.8 m wide: collinear points
    across = np.abs(1.5 * np.tan(ANGLES)) <= 0.4
    face[across] = 1.5 / np.cos(ANGLES[across])
    assert not fit(face)[2]
    rng = np.random.default_rng(3)
    rough = _disc_scan(local, 0.3)
    rough[rough < 8.0] += rng.normal(0.0, 0.05, size=int((rough < 8.0).sum()))  # 5 cm noise > 2 cm
    assert not fit(rough)[2]


@pytest.mark.parametrize("compiled", [True, False])
def test_a_pillar_the_robot_drives_past_reads_as_standing(compiled: bool) -> None:
    """The robot passes a 0.3 m pillar 0.9 m to its left at 0.5 m/s. The centroid of the visible
    arc turns with the bearing and reads as a speed; the circle's centre does not move."""

    def speed(config: TrackerConfig) -> float:
        tracker = MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES), config, compiled=compiled)
        for k in range(12):
            x = -1.0 + 0.05 * k
            tracker.update(_disc_scan((0.5 - x, 0.9), 0.3), (x, 0.0, 0.0), 0.1 * k)
        return float(np.hypot(*tracker._velocities.T).max())

    assert speed(TrackerConfig()) < 0.01
    assert speed(TrackerConfig(fit_residual=0.0, match_residual=0.0)) > 0.05  # the centroid's bias
    assert speed(TrackerConfig(fit_residual=0.0)) < 0.01  # matching the outline has none either


def _box_corner_scan(corner: tuple[float, float], size: float, far: float = 8.0) -> np.ndarray:
    """Ranges of an axis-aligned square box (robot frame: its corner nearest the robot at
    ``corner``, the box extending away in +x and +y) seen from the origin, per beam."""
    cx, cy = corner
    ranges = np.full(len(ANGLES), far)
    for i, a in enumerate(ANGLES):
        ux, uy = math.cos(a), math.sin(a)
        best = far
        if abs(ux) > 1e-12:  # the face x = cx, y in [cy, cy + size]
            t = cx / ux
            if t > 0 and cy <= t * uy <= cy + size:
                best = min(best, t)
        if abs(uy) > 1e-12:  # the face y = cy, x in [cx, cx + size]
            t = cy / uy
            if t > 0 and cx <= t * ux <= cx + size:
                best = min(best, t)
        ranges[i] = best
    return ranges


@pytest.mark.parametrize("compiled", [True, False])
def test_a_box_corner_the_robot_drives_past_reads_as_standing(compiled: bool) -> None:
    """A 0.8 m box's corner is neither circle nor line: the centroid of its two visible faces moves
    as the robot passes it (their visible shares change) and reads as moving. Matched to its last
    view's outline, it stands."""

    def speed(config: TrackerConfig) -> float:
        tracker = MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES), config, compiled=compiled)
        fastest = 0.0
        for k in range(20):
            x = -1.0 + 0.05 * k  # the robot drives along +x at 0.5 m/s; the corner is at (0.3, 0.5)
            tracker.update(_box_corner_scan((0.3 - x, 0.5), 0.8), (x, 0.0, 0.0), 0.1 * k)
            fastest = max(fastest, float(np.hypot(*tracker._velocities.T).max()))
        return fastest

    assert speed(TrackerConfig(match_residual=0.0)) > 0.15  # above min_speed: read as moving
    assert speed(TrackerConfig()) < 0.02  # measured 0.009 m/s, far below min_speed


def _view(ranges: np.ndarray) -> tuple[int, int]:
    """The beams [a, b) that hit something (range below 8 m): one object's cluster."""
    hit = np.flatnonzero(ranges < 8.0)
    return int(hit[0]), int(hit[-1]) + 1


def test_scan_matching_recovers_a_translation_worked_by_hand() -> None:
    """A box corner moved by (-0.03, 0.02) m between two scans from a standing robot comes out
    as that translation (both faces are seen: the motion is seen in full). A single straight face
    moved by (0.02, 0.03) m along and across itself gives only the motion across it (0.03 m along
    its normal, y), plus the prediction's component along it, which the scan cannot see."""
    from prsa_cli.safety._kernels import scan_match

    cos, sin, pose = np.cos(ANGLES), np.sin(ANGLES), np.zeros(3)
    before = _box_corner_scan((0.6, 0.4), 0.8)
    after = _box_corner_scan((0.57, 0.42), 0.8)
    for match in (scan_match, py_func(scan_match)):
        tx, ty, ok = match(after, cos, sin, pose, *_view(after), before, pose, *_view(before), 0.0, 0.0, 0.08)
        assert ok
        assert abs(tx + 0.03) < 1e-4 and abs(ty - 0.02) < 1e-4  # 4 Gauss-Newton steps: 7 µm off
    wall_before = _segment_scan((-0.5, 1.0), (0.5, 1.0))
    wall_after = _segment_scan((-0.48, 1.03), (0.52, 1.03))
    for predicted in (0.0, 0.015):
        tx, ty, ok = scan_match(wall_after, cos, sin, pose, *_view(wall_after), wall_before, pose,
                                *_view(wall_before), predicted, 0.0, 0.08)  # fmt: skip
        assert ok
        assert abs(ty - 0.03) < 1e-4 and abs(tx - predicted) < 1e-4


@pytest.mark.parametrize("compiled", [True, False])
def test_an_object_coming_in_at_the_edge_of_the_field_is_measured(compiled: bool) -> None:
    """A disc crossing into the field from its left edge at 0.4 m/s, towards the standing robot's
    front, is cut by the edge for its first steps. Its centroid moves with the cut, so with
    centroids it gets no velocity while it is cut and is not handed to the shield; its points
    matched to the last view's outline measure it from its second view on."""

    def speeds(config: TrackerConfig) -> list[float]:
        tracker = MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES), config, compiled=compiled)
        out = []
        for k in range(8):
            seen = tracker.update(_disc_scan((0.1 + 0.04 * k, 1.4 - 0.04 * k), 0.3), (0.0, 0.0, 0.0), 0.1 * k)
            out.append(float(np.hypot(*seen.velocities.T).max()) if len(seen.points) else 0.0)
        return out

    truth = 0.04 * math.sqrt(2.0) / 0.1  # [m/s]
    before, measured = speeds(TrackerConfig(match_residual=0.0)), speeds(TrackerConfig())
    assert before[:3] == [0.0] * 3  # cut by the edge in its first three views: nothing measured
    assert measured[0] == 0.0  # one view: no motion yet
    assert all(abs(v - truth) < 0.02 * truth for v in measured[1:] + before[3:]), (measured, before)


def _segment_scan(p: tuple[float, float], q: tuple[float, float], far: float = 8.0) -> np.ndarray:
    """Ranges of a straight segment p-q (robot frame) seen from the origin, worked out per beam."""
    ranges = np.full(len(ANGLES), far)
    (px, py), (qx, qy) = p, q
    for i, a in enumerate(ANGLES):
        ux, uy = math.cos(a), math.sin(a)
        ex, ey = qx - px, qy - py
        det = ux * (-ey) - uy * (-ex)  # solve t u = p + s e for (t, s)
        if abs(det) < 1e-12:
            continue
        t = (px * (-ey) - py * (-ex)) / det
        s = (ux * py - uy * px) / det
        if t > 0 and 0.0 <= s <= 1.0:
            ranges[i] = t
    return ranges


@pytest.mark.parametrize("compiled", [True, False])
def test_a_straight_piece_is_measured_across_itself_only(compiled: bool) -> None:
    """A straight piece 0.6 m long, 1.5 m ahead and across the robot's path. Sliding along itself
    at 0.3 m/s, as the visible piece of a wall does when the robot drives past it, it reads as
    standing; coming at the robot at 0.3 m/s, it is still tracked at that speed."""

    def velocity(config: TrackerConfig, along: float, towards: float) -> np.ndarray:
        tracker = MovingObstacleTracker(np.cos(ANGLES), np.sin(ANGLES), config, compiled=compiled)
        for k in range(8):
            x, y = 1.5 - towards * 0.1 * k, along * 0.1 * k
            tracker.update(_segment_scan((x, y - 0.3), (x, y + 0.3)), (0.0, 0.0, 0.0), 0.1 * k)
        assert len(tracker._velocities) == 1
        measured: np.ndarray = tracker._velocities[0]
        return measured

    centroids = TrackerConfig(line_width=0.0, match_residual=0.0)
    assert np.hypot(*velocity(centroids, 0.3, 0.0)) > 0.25  # a speed
    # the line's rule, and matching the outline (which sees the motion across the piece only)
    for config in (TrackerConfig(match_residual=0.0), TrackerConfig(line_width=0.0), TrackerConfig()):
        assert np.hypot(*velocity(config, 0.3, 0.0)) < 1e-6
        np.testing.assert_allclose(velocity(config, 0.0, 0.3), (-0.3, 0.0), atol=1e-6)
