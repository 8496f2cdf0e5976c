"""The classical planners behind the Policy contract of ``docs/architecture.md``.

``reset(env)`` / ``act(obs, env) -> a`` with a in [-1, 1]^2 (eq. 13), like a
learned agent, so ``prsa eval`` runs them through the same pipeline. They ignore
``obs`` and read what each planner is allowed to know from the env:

* APF (mapless): the LiDAR scan, the robot's pose, velocity and limits, the goal;
* MoveBase: the same plus the static map of ``env.unwrapped.world``.

MoveBase can give up ("no path"): :attr:`MoveBasePolicy.gave_up` turns True, with a
one-line :attr:`MoveBasePolicy.give_up_reason`, and every later action is a stop.
The episode then runs on to the env's time limit and ends "lost" -- unless the
runner ends it early on ``gave_up`` (it should: nothing can change after it), in
which case the outcome is still "lost" and the reason goes into the record.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from prsa_cli.env.kinematics import goal_state, velocity_to_action
from prsa_cli.planners.apf import apf_command
from prsa_cli.planners.config import APFConfig, MoveBaseConfig
from prsa_cli.planners.costmap import GridGeometry, pad_grid
from prsa_cli.planners.movebase import MoveBase, RobotModel, Scan


def _sim(env: Any) -> Any:
    return env.unwrapped.sim


def to_action(v: float, w: float, robot: Any) -> np.ndarray:
    """(v [m/s], w [rad/s]) -> a in [-1, 1]^2 (float32) for the env's eq. (13)."""
    a_v, a_w = velocity_to_action(v, w, robot.v_min, robot.v_max, robot.w_max)
    return np.clip(np.array([a_v, a_w], dtype=np.float32), -1.0, 1.0)


def read_scan(env: Any, beam_angles: np.ndarray) -> Scan:
    """The current scan, pose and velocity of the env's simulator."""
    sim = _sim(env)
    pose = sim.pose
    return Scan(
        pose=(float(pose.x), float(pose.y), float(pose.theta)),
        velocity=(float(sim.v), float(sim.w)),
        ranges=np.asarray(sim.ranges, dtype=np.float64),
        beam_angles=beam_angles,
        range_max=float(sim.lidar.range_max),
    )


def _beam_angles(env: Any) -> np.ndarray:
    return np.asarray(_sim(env).beam_angles, dtype=np.float64)


class APFPolicy:
    """Mapless APF (:mod:`prsa_cli.planners.apf`) as a navigation policy."""

    gave_up = False  # APF never gives up: a local minimum runs to the time limit ("lost")
    give_up_reason: str | None = None

    def __init__(self, cfg: APFConfig | None = None) -> None:
        self.cfg = cfg or APFConfig()
        self._angles = np.zeros(0)

    def reset(self, env: Any) -> None:
        self._angles = _beam_angles(env)

    def act(self, obs: np.ndarray, env: Any) -> np.ndarray:
        sim = _sim(env)
        robot = sim.robot
        pose = sim.pose
        goal = env.unwrapped.task.goal
        d_goal, bearing = goal_state(pose.x, pose.y, pose.theta, goal[0], goal[1])
        v, w = apf_command(
            np.asarray(sim.ranges, dtype=np.float64), self._angles, float(sim.lidar.range_max),
            d_goal, bearing, robot.radius, robot.v_max, robot.w_max, self.cfg,
        )  # fmt: skip
        return to_action(v, w, robot)


class MoveBasePolicy:
    """The MoveBase-style stack (:mod:`prsa_cli.planners.movebase`) as a navigation policy.

    The static costmap is built once per world (rasterised from its geometry) and
    reused across episodes; the obstacle layer and the plan start fresh each reset.
    """

    def __init__(self, cfg: MoveBaseConfig | None = None) -> None:
        self.cfg = cfg or MoveBaseConfig()
        self.stack: MoveBase | None = None
        self._built_for: tuple[Any, float] | None = None  # (world, robot radius) of the stack
        self._angles = np.zeros(0)

    def reset(self, env: Any) -> None:
        sim = _sim(env)
        world = env.unwrapped.world
        built = self._built_for
        if self.stack is None or built is None or built[0] is not world or built[1] != sim.robot.radius:
            self.stack = build_movebase(self.cfg, world, sim.robot, float(sim.dt))
            self._built_for = (world, float(sim.robot.radius))
        self._angles = _beam_angles(env)
        goal = env.unwrapped.task.goal
        self.stack.reset((float(goal[0]), float(goal[1])))

    def act(self, obs: np.ndarray, env: Any) -> np.ndarray:
        assert self.stack is not None, "call reset(env) before act()"
        v, w = self.stack.step(read_scan(env, self._angles))
        return to_action(v, w, _sim(env).robot)

    @property
    def gave_up(self) -> bool:
        return self.stack is not None and self.stack.gave_up

    @property
    def give_up_reason(self) -> str | None:
        return None if self.stack is None else self.stack.give_up_reason

    @property
    def oscillated(self) -> bool:
        """It gave up because its oscillation recovery ran out (it had not moved)."""
        return self.stack is not None and self.stack.give_up_trigger == "oscillation"


def build_movebase(cfg: MoveBaseConfig, world: Any, robot: Any, dt: float) -> MoveBase:
    """A :class:`MoveBase` for ``world`` (a ``WorldSpec``), given its static map as MoveBase is."""
    from prsa_cli.simulator.occupancy import rasterize

    grid = rasterize(world, cfg.costmap.resolution)
    data = np.asarray(grid.data, dtype=np.bool_)
    geometry = GridGeometry(
        float(grid.resolution), (float(grid.origin[0]), float(grid.origin[1])), data.shape
    )
    # rasterize leaves out boundary walls on the grid's edge; the padding must not open them up
    enclosed = bool(getattr(world, "walls", False))
    occupied, geometry = pad_grid(data, geometry, cfg.costmap.map_padding, fill=enclosed)
    model = RobotModel(
        radius=float(robot.radius),
        v_max=float(robot.v_max),
        w_max=float(robot.w_max),
        dt=dt,
        accel_lin=robot.accel_lin,
        accel_ang=robot.accel_ang,
    )
    return MoveBase(cfg, model, occupied, geometry)
