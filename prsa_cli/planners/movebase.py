"""A MoveBase-style navigation stack: global planner + DWA + recovery behaviours.

Like ROS ``move_base`` with a static map:

* **Global costmap**: the static map (rasterised from the world geometry; MoveBase
  is given the map) plus the LiDAR obstacle layer, inflated. The global plan
  (:mod:`prsa_cli.planners.global_planner`) is recomputed every
  ``1 / planner_frequency`` s, and whenever the controller fails.
* **Local costmap**: a rolling window of ``local_size`` around the robot built
  from the obstacle layer alone, so moving obstacles are seen only through the
  LiDAR; the DWA (:mod:`prsa_cli.planners.dwa`) follows the plan on it.
* **Recovery** (``move_base``'s state machine): when no plan is found for
  ``planner_patience`` s, or no valid DWA trajectory for ``controller_patience`` s,
  or the robot has not moved ``oscillation_distance`` in ``oscillation_timeout`` s,
  the next behaviour of ``recovery.behaviors`` runs (clear the obstacle marks
  outside a square around the robot, or rotate in place 360 degrees). The
  sequence starts afresh when the condition that triggered it clears (a valid DWA
  command after a controller failure, a new plan after a planning failure,
  ``oscillation_distance`` travelled after an oscillation). When the sequence is
  exhausted, MoveBase gives up.
* **Giving up** ("no path"): :attr:`MoveBase.gave_up` becomes True with a one-line
  :attr:`MoveBase.give_up_reason`, and every later command is a stop. A goal that
  lies inside an obstacle (or its inscribed radius) or is unreachable on the
  static costmap gives up at once, since no recovery can change the map.

All times are simulated: one :meth:`MoveBase.step` is one control period ``dt``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np

from prsa_cli.planners.config import MoveBaseConfig
from prsa_cli.planners.costmap import (
    Costmap,
    GridGeometry,
    ObstacleLayer,
    local_costmap,
    make_costmap,
)
from prsa_cli.planners.dwa import DWAResult, OscillationFlags, dwa_step, local_plan, prune_plan
from prsa_cli.planners.global_planner import PlanResult, plan


@dataclass(frozen=True)
class RobotModel:
    """What the stack knows about the robot."""

    radius: float  # [m] footprint radius
    v_max: float  # [m/s]
    w_max: float  # [rad/s]
    dt: float  # [s] control period
    accel_lin: float | None = None  # [m/s^2] the robot's own limit, if any (tightens acc_lim_x)
    accel_ang: float | None = None  # [rad/s^2] likewise for acc_lim_theta


@dataclass(frozen=True)
class Scan:
    """One LiDAR scan with the pose and velocity it was taken at."""

    pose: tuple[float, float, float]  # x [m], y [m], theta [rad]
    velocity: tuple[float, float]  # v [m/s], w [rad/s]
    ranges: np.ndarray  # (n,) [m]
    beam_angles: np.ndarray  # (n,) [rad] robot frame
    range_max: float  # [m] a return at this range means "no hit"


class State(Enum):
    PLANNING = "planning"
    CONTROLLING = "controlling"
    ROTATING = "rotating"  # rotate recovery in progress
    GAVE_UP = "gave_up"


@dataclass(frozen=True)
class StepTimes:
    """Wall-clock cost of the last step's parts [s] (for ``prsa bench planners``)."""

    replan: float | None  # global costmap + plan; None when no plan was computed this step
    local_costmap: float | None  # rolling-window costmap; None when the controller did not run
    dwa: float | None  # DWA sampling and scoring; None when it did not run

    @property
    def local(self) -> float | None:
        """The whole local step (costmap + DWA) [s]."""
        if self.local_costmap is None or self.dwa is None:
            return None
        return self.local_costmap + self.dwa


class MoveBase:
    """The stack for one world; :meth:`reset` starts a new goal, :meth:`step` gives (v, w)."""

    def __init__(
        self, cfg: MoveBaseConfig, robot: RobotModel, static_occupied: np.ndarray, geometry: GridGeometry
    ) -> None:
        """``static_occupied`` (rows, cols) bool on ``geometry``: the map MoveBase is given."""
        self.cfg = cfg
        self.robot = robot
        self.geometry = geometry
        self.inscribed_radius = robot.radius + cfg.costmap.footprint_padding  # [m]
        self.static_occupied = static_occupied
        self.static_costmap = self._inflate(static_occupied)
        self.layer = ObstacleLayer(geometry, cfg.costmap.obstacle_range, cfg.costmap.raytrace_range)
        self.oscillation = OscillationFlags(cfg.dwa.oscillation_reset_dist, cfg.dwa.oscillation_reset_angle)
        # the dynamic window never assumes more acceleration than the robot has
        limits: dict[str, float] = {}
        if robot.accel_lin is not None:
            limits["acc_lim_x"] = min(cfg.dwa.acc_lim_x, robot.accel_lin)
        if robot.accel_ang is not None:
            limits["acc_lim_theta"] = min(cfg.dwa.acc_lim_theta, robot.accel_ang)
        self.dwa_cfg = cfg.dwa.model_copy(update=limits)
        self.goal: tuple[float, float] = (0.0, 0.0)
        self.reset(self.goal)

    # --- episode state -------------------------------------------------------------------

    def reset(self, goal: tuple[float, float]) -> None:
        """Forget the last goal and the sensed obstacles; navigate to ``goal`` [m]."""
        self.goal = (float(goal[0]), float(goal[1]))
        self.layer.reset()
        self.oscillation.reset()
        self.time = 0.0  # [s] simulated
        self.pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.state = State.PLANNING
        self.path: np.ndarray | None = None
        self.last_plan_time = -math.inf  # [s]
        self.last_valid_plan = 0.0  # [s]
        self.last_valid_control = 0.0  # [s]
        self.oscillation_pose: tuple[float, float] | None = None
        self.last_oscillation_reset = 0.0  # [s]
        self.recovery_index = 0
        self.recovery_trigger = ""
        self.rotated = 0.0  # [rad] turned so far by the rotate recovery
        self.last_theta = 0.0  # [rad]
        self.gave_up = False
        self.give_up_reason: str | None = None
        # what made it give up: "static" (no path on the static map), or the recovery trigger
        # whose sequence ran out ("planner", "controller", "oscillation")
        self.give_up_trigger: str | None = None
        self.last_plan: PlanResult | None = None
        self.last_dwa: DWAResult | None = None
        self.times = StepTimes(None, None, None)
        self.recoveries_run: list[str] = []
        self.fallback_plans = 0  # plans taken from the static map because the marked one had none

    # --- costmaps -------------------------------------------------------------------------

    def _inflate(self, occupied: np.ndarray) -> Costmap:
        c = self.cfg.costmap
        return make_costmap(
            occupied, self.geometry, self.inscribed_radius, c.inflation_radius, c.cost_scaling_factor
        )

    def global_costmap(self) -> Costmap:
        """Static map plus the current obstacle marks, inflated."""
        if not self.layer.marks.any():
            return self.static_costmap
        return self._inflate(self.static_occupied | self.layer.marks)

    def local_costmap(self, position: tuple[float, float]) -> Costmap:
        c = self.cfg.costmap
        return local_costmap(
            self.layer.marks, self.geometry, position, c.local_size,
            self.inscribed_radius, c.inflation_radius, c.cost_scaling_factor,
        )  # fmt: skip

    # --- one control period ---------------------------------------------------------------

    def step(self, scan: Scan) -> tuple[float, float]:
        """Sense, plan and control for one period; returns the command (v [m/s], w [rad/s])."""
        self.pose = scan.pose
        self.layer.update(scan.pose, scan.ranges, scan.beam_angles, scan.range_max)
        self.times = StepTimes(None, None, None)
        command = self._decide(scan)
        self.time += self.robot.dt
        return command

    def _decide(self, scan: Scan) -> tuple[float, float]:
        if self.state is State.ROTATING:
            return self._rotate()
        if self.state is not State.GAVE_UP:
            self._check_oscillation()
        if self.state is not State.CONTROLLING and self.state is not State.PLANNING:
            return self._recovering()

        rate = self.cfg.global_planner.planner_frequency
        due = rate > 0.0 and self.time - self.last_plan_time >= 1.0 / rate - 1e-9
        if self.state is State.PLANNING or self.path is None or due:
            t0 = time.perf_counter()
            self._replan()
            self.times = StepTimes(time.perf_counter() - t0, None, None)
            if self.gave_up:
                return 0.0, 0.0
            if self.path is None:
                if self.time - self.last_valid_plan > self.cfg.recovery.planner_patience:
                    self._start_recovery("planner")
                return self._recovering()

        result = self._control(scan)
        if result.valid:
            self.last_valid_control = self.time
            if self.recovery_trigger == "controller":  # the recoveries worked: start the sequence afresh
                self.recovery_index = 0
            return result.v, result.w
        if self.time - self.last_valid_control > self.cfg.recovery.controller_patience:
            self._start_recovery("controller")
        else:  # as move_base: a failed control step asks for a new plan, with fresh planner patience
            self.state = State.PLANNING
            self.last_valid_plan = self.time
        return self._recovering()

    def _recovering(self) -> tuple[float, float]:
        """The command while not following a plan: rotate if a rotate recovery runs, else stop."""
        return self._rotate() if self.state is State.ROTATING else (0.0, 0.0)

    def _replan(self) -> None:
        position = (self.pose[0], self.pose[1])
        result = plan(self.global_costmap(), position, self.goal, self.cfg.global_planner)
        self.last_plan = result
        self.last_plan_time = self.time
        if result.ok:
            self.path = result.path
            self.last_valid_plan = self.time
            self.state = State.CONTROLLING
            if self.recovery_trigger == "planner":
                self.recovery_index = 0
            return
        # A plan that fails on the static map alone will never succeed: no recovery can move walls.
        static = (
            result
            if not self.layer.marks.any()
            else plan(self.static_costmap, position, self.goal, self.cfg.global_planner)
        )
        if not static.ok:
            self._give_up(f"no path: {static.reason} (static map)", "static")
            return
        if self.cfg.global_planner.static_fallback:  # the map has a way: follow it, as map_guide does
            self.path = static.path
            self.last_valid_plan = self.time
            self.state = State.CONTROLLING
            self.fallback_plans += 1
            if self.recovery_trigger == "planner":
                self.recovery_index = 0
            return
        if self.state is State.PLANNING:
            self.path = None  # while controlling, a failed replan keeps the previous plan (move_base)

    def _control(self, scan: Scan) -> DWAResult:
        """Local costmap and DWA on the current plan; times both parts."""
        assert self.path is not None
        x, y, _theta = scan.pose
        pruned = prune_plan(self.path, (x, y), self.cfg.dwa.prune_distance)
        if pruned is None:  # the robot left its plan: replan from here
            self.state = State.PLANNING
            self.path = None
            return DWAResult(0.0, 0.0, False, -2.0, np.zeros((0, 2)), np.zeros(0))
        self.path = pruned
        local = local_plan(pruned, (x, y), self.cfg.costmap.local_size / 2.0)
        t0 = time.perf_counter()
        costmap = self.local_costmap((x, y))
        t1 = time.perf_counter()
        result = dwa_step(
            scan.pose, scan.velocity, local, costmap, self.dwa_cfg, self.robot.dt, self.oscillation,
            w_max=self.robot.w_max,
        )  # fmt: skip
        self.times = StepTimes(self.times.replan, t1 - t0, time.perf_counter() - t1)
        self.last_dwa = result
        return result

    # --- recovery --------------------------------------------------------------------------

    def _check_oscillation(self) -> None:
        rec = self.cfg.recovery
        position = (self.pose[0], self.pose[1])
        if (
            self.oscillation_pose is None
            or math.dist(position, self.oscillation_pose) >= rec.oscillation_distance
        ):
            self.oscillation_pose = position
            self.last_oscillation_reset = self.time
            if self.recovery_trigger == "oscillation":
                self.recovery_index = 0
            return
        if (
            rec.oscillation_timeout > 0.0
            and self.time - self.last_oscillation_reset > rec.oscillation_timeout
        ):
            self._start_recovery("oscillation")

    def _start_recovery(self, trigger: str) -> None:
        rec = self.cfg.recovery
        self.recovery_trigger = trigger
        self.last_oscillation_reset = self.time
        if self.recovery_index >= len(rec.behaviors):
            why = {
                "planner": f"no global plan for {rec.planner_patience:g} s",
                "controller": f"no valid DWA trajectory for {rec.controller_patience:g} s",
                "oscillation": f"moved < {rec.oscillation_distance:g} m in {rec.oscillation_timeout:g} s",
            }[trigger]
            last = self.last_plan.reason if self.last_plan is not None and not self.last_plan.ok else ""
            self._give_up(
                f"no path: {why} after {len(rec.behaviors)} recovery behaviours"
                + (f"; {last}" if last else ""),
                trigger,
            )
            return
        behavior = rec.behaviors[self.recovery_index]
        self.recovery_index += 1
        self.recoveries_run.append(behavior)
        self.last_valid_plan = self.time  # the planner gets its patience again after each behaviour
        center = (self.pose[0], self.pose[1])
        if behavior == "conservative_reset":
            self.layer.clear_outside(center, rec.conservative_reset_dist)
            self.state = State.PLANNING
        elif behavior == "aggressive_reset":
            self.layer.clear_outside(center, rec.aggressive_reset_factor * self.inscribed_radius)
            self.state = State.PLANNING
        elif behavior == "clear_around":
            self.layer.clear_inside(center, rec.clear_around_dist)
            self.state = State.PLANNING
        else:  # rotate
            self.state = State.ROTATING
            self.rotated = 0.0
            self.last_theta = self.pose[2]

    def _rotate(self) -> tuple[float, float]:
        """Rotate recovery: turn in place until 2 pi has been turned, then plan again."""
        theta = self.pose[2]
        self.rotated += abs(math.remainder(theta - self.last_theta, math.tau))
        self.last_theta = theta
        if self.rotated >= math.tau - 1e-3:
            self.state = State.PLANNING
            return 0.0, 0.0
        return 0.0, min(self.cfg.recovery.rotate_speed, self.robot.w_max)

    def _give_up(self, reason: str, trigger: str) -> None:
        self.state = State.GAVE_UP
        self.gave_up = True
        self.give_up_reason = reason
        self.give_up_trigger = trigger
        self.path = None

    @property
    def status(self) -> str:
        """``"running"`` or ``"no_path"`` (MoveBase gave up; see :attr:`give_up_reason`)."""
        return "no_path" if self.gave_up else "running"
