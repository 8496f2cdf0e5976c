"""A safety shield between any policy and the robot (paper section 6: "mandatory constraints").

Each control step the shield gets the commanded velocity (v, ω) and the current scan. It
predicts where the robot goes if it follows the command for one control period ``dt``
and then brakes to a stop at its maximum deceleration *along the same arc*; the command
is **admissible** when every predicted centre position stays at least
``collision_distance + margin`` from every scan point (``margin`` 0.01 m: with 0.05 m the
shield stopped policies that pass walls at 0.36-0.40 m, and SR fell by up to 5 points in
senv2/senv3; docs/safety.md). An inadmissible command is
replaced by the admissible candidate closest to it in the normalised metric

    ‖((v − v_cmd) / v_max, (ω − ω_cmd) / ω_max)‖₂,

searched over a grid of (v, ω) within the robot's limits. A standing rotation (v = 0) is
always admissible for the round robot: turning in place moves no part of it closer to
anything, so the shield never leaves the robot without an action.

**Moving obstacles.** Given the robot's pose each step, the shield tracks clusters of scan
points from scan to scan (:mod:`.obstacle_tracking`). The points of a cluster closing in are
extrapolated at its observed velocity over ``moving_horizon`` seconds, and each candidate
is followed at constant (v, ω) over the same time: a candidate **conflicts** when the robot
would come within ``collision_distance + moving_margin`` of an extrapolated point at the
same instant, and its time to conflict is when. A command that conflicts is replaced too: by the nearest
statically admissible candidate without conflict, or, when every one conflicts, by the
one whose conflict comes latest (nearest to the command among equals). Static safety
is never traded: every candidate considered is admissible as above.

**Deadlock.** A policy that drives into a wall gets the same scan, and so sends the same
command, on every step the shield stops it; when that command barely turns, the robot
stands still until time runs out. So once ``unstick_after`` steps in a row ended in a
replaced command with v = 0, the replacement turns in place at ``w_max``: towards the
commands' mean turn over those steps, or, when they hardly turn, towards the side of the
scan with more room, until the shield lets a command pass again (move_base's rotate
recovery). The mean, not the last command: a policy wavering beside a corner may end its
streak turning the other way, and a rotation against its intent is undone as soon as the
policy turns in place itself (docs/safety.md, Deadlock). A standing
rotation is admissible, so this trades nothing away.

Assumptions (documented, not hidden): the scan is the robot's only knowledge, static
points stay where they are during the horizon, moving ones keep their velocity, and the
braking deceleration is the robot's ``accel_lin`` (with unlimited acceleration the robot
stops within the step). Nothing behind the robot (outside the LiDAR's field) is known.

Units: metres, seconds, radians; scan index 0 = rightmost beam (prsa's convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from prsa_cli.safety.obstacle_tracking import MovingObstacleTracker, MovingPoints, TrackerConfig
from prsa_cli.simulator.simulator import D_COLL

FloatArray = NDArray[np.float64]
MIN_SPEED = 1e-6  # [m/s] below this a command moves the robot by less than a micrometre per step


@dataclass(frozen=True)
class ShieldConfig:
    collision_distance: float = D_COLL  # [m] centre-to-surface distance that counts as a collision
    margin: float = 0.01  # [m] kept on top of it from every scan point
    moving_margin: float = 0.05  # [m] kept on top of it from extrapolated moving points
    v_samples: int = 6  # candidate linear speeds, v_min..v_max
    w_samples: int = 17  # candidate angular speeds, -w_max..w_max
    arc_samples: int = 12  # predicted positions along the horizon
    moving_horizon: float = 3.0  # [s] moving points are extrapolated this far; 0 = static points only
    # (2.5 until the outline matching; 3.0 had fewer collisions on all three task sets, docs/safety.md)
    moving_samples: int = 25  # instants checked over it
    escape_tolerance: float = 0.3  # [s] when every candidate conflicts, last step's choice is kept while
    # its conflict comes at most this much earlier than the latest one
    unstick_after: int = 10  # [control steps] of commands replaced by a stop, after which the stop
    # turns at full rate (0: never); see "Deadlock" in the module docstring


@dataclass(frozen=True)
class Decision:
    v: float  # [m/s]
    w: float  # [rad/s]
    intervened: bool
    change: float  # the metric distance between the command and the decision
    moving_points: int = 0  # scan points tracked as closing in this step


class SafetyShield:
    """The shield for one robot and LiDAR; :meth:`filter` is called once per control step."""

    def __init__(
        self,
        *,
        n_beams: int,
        fov_deg: float,
        v_min: float,
        v_max: float,
        w_max: float,
        dt: float,
        decel: float | None = None,
        config: ShieldConfig | None = None,
        tracker: TrackerConfig | None = None,
        compiled: bool = True,
    ) -> None:
        self.config = config or ShieldConfig()
        self.compiled = compiled  # False: the numpy reference throughout (tests check both agree)
        fov = math.radians(fov_deg)
        # beam i at the centre of its share of the field, as prsa's LiDAR (simulator/lidar.py) has it
        self.angles = -fov / 2.0 + (np.arange(n_beams) + 0.5) * (fov / n_beams)
        self.cos, self.sin = np.cos(self.angles), np.sin(self.angles)
        self._points_out = np.empty((n_beams, 2))
        self.v_min, self.v_max, self.w_max, self.dt = float(v_min), float(v_max), float(w_max), float(dt)
        self._scale = np.array([max(self.v_max, 1e-9), self.w_max])  # of the metric over (v, ω)
        self.decel = None if decel is None else float(decel)
        self.clearance = self.config.collision_distance + self.config.margin
        self.moving_clearance = self.config.collision_distance + self.config.moving_margin
        vs = np.linspace(self.v_min, self.v_max, self.config.v_samples)
        ws = np.linspace(-self.w_max, self.w_max, self.config.w_samples)
        self.candidates = np.array([(v, w) for v in vs for w in ws], dtype=np.float64)
        self.reach = self.horizon(self.v_max) + self.clearance  # scan points farther away never matter
        self._candidate_arcs = np.stack(
            [self._arc(float(v), float(w)) if v > MIN_SPEED else np.zeros((self.config.arc_samples, 2))
             for v, w in self.candidates]
        )  # fmt: skip
        cfg = self.config
        self.times = np.linspace(0.0, cfg.moving_horizon, cfg.moving_samples + 1)[1:]
        self._candidate_paths = np.stack([self.path(float(v), float(w)) for v, w in self.candidates])
        self.tracker = (
            MovingObstacleTracker(self.cos, self.sin, tracker, compiled=compiled)
            if cfg.moving_horizon > 0
            else None
        )
        self._steps = 0
        self._evading: int | None = None  # the candidate chosen last step to get out of a conflict
        self._stopped = 0  # steps in a row the command was replaced by a stop
        self._w_sum = 0.0  # [rad/s] the sum of the commands' ω over those steps
        self._turn = 0.0  # the direction of the recovery rotation, once it started (+1 left, -1 right)

    def reset(self) -> None:
        """Forget the tracked obstacles (a new episode, or the robot was moved)."""
        if self.tracker is not None:
            self.tracker.reset()
        self._steps = 0
        self._evading = None
        self._stopped, self._w_sum, self._turn = 0, 0.0, 0.0

    @property
    def stops_in_a_row(self) -> int:
        """Steps in a row that ended in a command replaced by a stop (the deadlock count)."""
        return self._stopped

    @property
    def rotation(self) -> float:
        """The deadlock rotation's direction once it started: +1 left, -1 right, 0 none."""
        return self._turn

    def path(self, v: float, w: float) -> FloatArray:
        """(moving_samples, 2) [m] the centre at each instant of ``times`` when (v, w) is kept."""
        t = self.times
        if abs(w) < 1e-9:
            return np.stack([v * t, np.zeros_like(t)], axis=1)
        return np.stack([v * np.sin(w * t) / w, v * (1.0 - np.cos(w * t)) / w], axis=1)

    def time_to_conflict(self, v: float, w: float, moving: MovingPoints) -> float:
        """[s] first instant at which (v, w), kept, meets an extrapolated moving point; inf if none."""
        if moving.points.size == 0:
            return math.inf
        path = self.path(v, w)  # (K, 2)
        where = moving.points[None, :, :] + moving.velocities[None, :, :] * self.times[:, None, None]
        hit = (((where - path[:, None, :]) ** 2).sum(axis=2) < self.moving_clearance**2).any(axis=1)
        return float(self.times[int(np.argmax(hit))]) if hit.any() else math.inf

    def horizon(self, v: float) -> float:
        """[m] distance travelled along the arc: one step at ``v``, then braking to a stop."""
        v = max(v, 0.0)
        braking = 0.0 if self.decel is None else v * v / (2.0 * self.decel)
        return v * self.dt + braking

    def _points(self, ranges: FloatArray) -> FloatArray:
        """(P, 2) [m] the scan's points within reach, robot frame, in beam order."""
        if self.compiled:
            from prsa_cli.safety._kernels import scan_points_kernel

            count = scan_points_kernel(ranges, self.cos, self.sin, self.reach, self._points_out)
            return self._points_out[:count]  # a view: valid until the next call
        near = ranges < self.reach
        return np.stack([ranges[near] * self.cos[near], ranges[near] * self.sin[near]], axis=1)

    def _command_admissible(self, v: float, w: float, ranges: FloatArray, points: FloatArray) -> bool:
        """:meth:`admissible` of the command; compiled, straight from the scan."""
        if v <= MIN_SPEED or points.size == 0 or not self.compiled:
            return self.admissible(v, w, points)
        from prsa_cli.safety._kernels import command_clear_kernel

        return bool(
            command_clear_kernel(
                v, w, self.horizon(v), self.config.arc_samples, ranges, self.cos, self.sin,
                self.reach, self.clearance * self.clearance,
            )
        )  # fmt: skip

    def admissible(self, v: float, w: float, points: FloatArray) -> bool:
        """Whether (v, w) keeps the predicted centre ``clearance`` away from every point."""
        if v <= MIN_SPEED or points.size == 0:
            return True  # a standing rotation (or a creep that moves nothing), or nothing within reach
        arc = self._arc(v, w)
        d2 = ((arc[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
        return bool(d2.min() >= self.clearance * self.clearance)

    def _arc(self, v: float, w: float) -> FloatArray:
        s = np.linspace(0.0, self.horizon(v), self.config.arc_samples)
        kappa = w / v
        if abs(kappa) < 1e-9:
            return np.stack([s, np.zeros_like(s)], axis=1)
        return np.stack([np.sin(kappa * s) / kappa, (1.0 - np.cos(kappa * s)) / kappa], axis=1)

    def filter(
        self,
        ranges: FloatArray,
        v_cmd: float,
        w_cmd: float,
        pose: tuple[float, float, float] | None = None,
        time: float | None = None,
    ) -> Decision:
        """The command if admissible (and without conflict), else the closest admissible candidate
        (see the module docstring). ``pose`` (x, y, yaw) [m, rad] in the odometry frame, given every
        step, turns on the tracking of moving obstacles; ``time`` [s] defaults to steps × dt."""
        v_cmd = min(max(float(v_cmd), self.v_min), self.v_max)
        w_cmd = min(max(float(w_cmd), -self.w_max), self.w_max)
        scan = np.ascontiguousarray(ranges, dtype=np.float64)
        points = self._points(scan)
        moving = MovingPoints.none()
        if pose is not None and self.tracker is not None:
            now = self._steps * self.dt if time is None else float(time)
            moving = self.tracker.update(scan, pose, now)
        self._steps += 1
        n_moving = len(moving.points)
        if self._command_admissible(v_cmd, w_cmd, scan, points) and (
            self.time_to_conflict(v_cmd, w_cmd, moving) == math.inf
        ):
            self._evading = None
            self._stopped, self._w_sum, self._turn = 0, 0.0, 0.0
            return Decision(v_cmd, w_cmd, False, 0.0, n_moving)
        v, w = self._replacement(v_cmd, w_cmd, points, moving)
        v, w = self._unstick(v, w, w_cmd, scan)
        return Decision(v, w, True, _metric(v, w, v_cmd, w_cmd, self._scale), n_moving)

    def _unstick(self, v: float, w: float, w_cmd: float, scan: FloatArray) -> tuple[float, float]:
        """The replacement (v, w), turned into a full-rate rotation once the robot has been held
        still for ``unstick_after`` steps (see the module docstring)."""
        after = self.config.unstick_after
        if v > MIN_SPEED or after <= 0:
            self._stopped, self._w_sum, self._turn = 0, 0.0, 0.0
            return v, w
        self._stopped += 1
        self._w_sum += w_cmd
        if self._stopped <= after:
            return v, w
        if self._turn == 0.0:
            w_mean = self._w_sum / self._stopped
            if abs(w_mean) > 0.1 * self.w_max:
                self._turn = math.copysign(1.0, w_mean)
            else:  # beam 0 is the rightmost: the left half has the larger indices
                half = len(scan) // 2
                self._turn = 1.0 if float(scan[half:].sum()) >= float(scan[:half].sum()) else -1.0
        return 0.0, self._turn * self.w_max

    def _replacement(
        self, v_cmd: float, w_cmd: float, points: FloatArray, moving: MovingPoints
    ) -> tuple[float, float]:
        """The admissible candidate that replaces an inadmissible (or conflicting) command."""
        n_moving = len(moving.points)
        scale = self._scale
        ok = self._admissible_all(points)
        if self.compiled:
            from prsa_cli.safety._kernels import choose_kernel

            ttc = self._conflict_times(ok, moving)
            evading = -1 if self._evading is None else self._evading
            chosen, latest = choose_kernel(
                self.candidates, v_cmd, w_cmd, scale, ok, ttc, evading, self.config.escape_tolerance
            )
            if chosen < 0:  # unreachable while v_min <= 0 (a standing rotation is a candidate)
                return max(0.0, self.v_min), w_cmd
            self._evading = chosen if latest < math.inf or n_moving else None
            return float(self.candidates[chosen, 0]), float(self.candidates[chosen, 1])
        cost = (((self.candidates - (v_cmd, w_cmd)) / scale) ** 2).sum(axis=1)
        if ok.any():
            ttc = self._conflict_times(ok, moving)
            latest = ttc[ok].max()  # inf: some candidate has no conflict
            best = ok & (ttc >= latest - (0.0 if latest == math.inf else self.config.escape_tolerance))
            last = self._evading
            if latest < math.inf and last is not None and best[last]:
                i = last  # keep evading the same way: switching every step is what gets a robot hit
            else:
                i = int(np.flatnonzero(best)[np.argmin(cost[best])])  # the closest of those
            self._evading = i if latest < math.inf or n_moving else None
            v, w = float(self.candidates[i, 0]), float(self.candidates[i, 1])
        else:  # unreachable while v_min <= 0 (a standing rotation is a candidate)
            v, w = max(0.0, self.v_min), w_cmd
        return v, w

    def _conflict_times(self, ok: NDArray[np.bool_], moving: MovingPoints) -> FloatArray:
        """:meth:`time_to_conflict` of every candidate marked ``ok`` (others: -inf)."""
        ttc = np.full(len(self.candidates), -math.inf)
        if moving.points.size == 0:
            ttc[ok] = math.inf
            return ttc
        if not self.compiled:  # the reference, candidate by candidate
            for i in np.flatnonzero(ok):
                ttc[i] = self.time_to_conflict(
                    float(self.candidates[i, 0]), float(self.candidates[i, 1]), moving
                )
            return ttc
        from prsa_cli.safety._kernels import conflict_kernel

        conflict_kernel(
            self._candidate_paths,
            self.times,
            ok,
            moving.points,
            moving.velocities,
            self.moving_clearance**2,
            ttc,
        )
        return ttc

    def _admissible_all(self, points: FloatArray) -> NDArray[np.bool_]:
        """:meth:`admissible` of every candidate at once (the compiled kernel, or the numpy reference)."""
        ok = np.empty(len(self.candidates), dtype=np.bool_)
        moving = self.candidates[:, 0] > MIN_SPEED
        if points.size == 0:
            ok[:] = True
            return ok
        if not self.compiled:  # the same test, as one array expression
            d2 = ((self._candidate_arcs[:, :, None, :] - points[None, None, :, :]) ** 2).sum(axis=3)
            return np.asarray((d2.min(axis=(1, 2)) >= self.clearance**2) | ~moving)
        from prsa_cli.safety._kernels import admissible_kernel

        admissible_kernel(self._candidate_arcs, moving, np.ascontiguousarray(points), self.clearance**2, ok)
        return ok


def _metric(v: float, w: float, v_cmd: float, w_cmd: float, scale: FloatArray) -> float:
    return float(math.hypot((v - v_cmd) / scale[0], (w - w_cmd) / scale[1]))
