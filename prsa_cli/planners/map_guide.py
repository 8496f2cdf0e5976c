"""Map guidance (paper section 6, future work): a global path on the map, and on it the
sub-goal that a learned local planner drives to.

With a map, the MoveBase stack's global planner (:mod:`.global_planner`) plans a path
from the robot to the goal. The learned policy receives as its goal the point of that
path ``LOOKAHEAD`` metres ahead of the robot's nearest path point (or the goal itself,
once it is closer than that): its observation and network are unchanged, only the goal it
sees moves. The path is planned again every ``REPLAN_PERIOD`` control steps, and at once
when the robot is more than ``DEVIATION`` from it; each plan uses the map plus the
obstacles the LiDAR has marked (MoveBase's obstacle layer), so that a path through an
obstacle the map does not show is planned around. When the marks close every way, the plan
uses the map alone (as move_base's recovery clears the obstacle layer). When the planner finds no path the
guide says so (:class:`NoPathError`), with the planner's reason: the caller decides (the
evaluation ends the episode as "lost", since a mapless policy would be guessing).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.planners.config import GlobalPlannerConfig
from prsa_cli.planners.costmap import Costmap
from prsa_cli.planners.global_planner import plan

if TYPE_CHECKING:
    from prsa_cli.env.policy import NavigationPolicy

LOOKAHEAD = 1.0  # [m] along the path, from the robot's nearest path point (docs/safety.md: 1.0 vs 1.5-2.5)
GUIDE_INFLATION_RADIUS = 0.8  # [m] the guide's costmap inflation, as its results were measured
GUIDE_COST_SCALING = 5.0  # [1/m] the guide's inflation decay, as its results were measured
REPLAN_PERIOD = 20  # [control steps] = 2 s at dt = 0.1 s
DEVIATION = 0.5  # [m] from the path that triggers a replan


class NoPathError(Exception):
    """The global planner found no path to the goal."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class Subgoal:
    x: float  # [m]
    y: float  # [m]
    replanned: bool  # a new global path was planned at this step
    is_goal: bool  # the sub-goal is the goal itself (the path ends within the look-ahead)


class MapGuide:
    """Sub-goals on a global plan; :meth:`subgoal` is called once per control step."""

    def __init__(
        self,
        costmap: Costmap,
        goal: tuple[float, float],
        *,
        lookahead: float = LOOKAHEAD,
        replan_period: int = REPLAN_PERIOD,
        deviation: float = DEVIATION,
        planner: GlobalPlannerConfig | None = None,
        costmap_now: Callable[[], Costmap] | None = None,
    ) -> None:
        if lookahead <= 0 or replan_period < 1 or deviation <= 0:
            raise ValueError("lookahead and deviation must be > 0 m, replan_period >= 1 step")
        self.costmap, self.goal = costmap, (float(goal[0]), float(goal[1]))
        self.static_costmap = costmap  # the map alone: what no sensed obstacle can change
        self.lookahead, self.replan_period, self.deviation = lookahead, replan_period, deviation
        self.planner = planner or GlobalPlannerConfig()
        self.costmap_now = costmap_now  # the map plus what the robot sees now, when given: plans use it
        self.path: np.ndarray | None = None  # (n, 2) [m]
        self._planned_at = -1
        self.replans = 0

    def subgoal(self, x: float, y: float, step: int) -> Subgoal:
        """The sub-goal for the robot at (x, y) [m] at control step ``step``; raises :class:`NoPathError`."""
        replanned = False
        due = self.path is None or step - self._planned_at >= self.replan_period
        if due or self._distance_to_path(x, y) > self.deviation:
            if self.costmap_now is not None:
                self.costmap = self.costmap_now()
            result = plan(self.costmap, (x, y), self.goal, self.planner)
            if not result.ok and self.costmap is not self.static_costmap:
                # what the LiDAR marked closes every way (a wall seen a cell off the map's, inflated
                # over the goal, say): route on the map alone, as move_base's recovery clears the
                # obstacle layer; the learned local planner still avoids what it sees
                result = plan(self.static_costmap, (x, y), self.goal, self.planner)
            if not result.ok or result.path is None:
                raise NoPathError(result.reason)
            self.path, self._planned_at, replanned = result.path, step, True
            self.replans += 1
        assert self.path is not None
        point, is_goal = self._ahead(x, y)
        return Subgoal(point[0], point[1], replanned, is_goal)

    def reachable_on_map(self, x: float, y: float) -> bool:
        """Whether the map alone has a path from (x, y) [m] to the goal. If not, none ever will:
        sensed obstacles only add to the map."""
        return plan(self.static_costmap, (x, y), self.goal, self.planner).ok

    def _distance_to_path(self, x: float, y: float) -> float:
        if self.path is None:
            return math.inf
        return float(np.min(np.hypot(self.path[:, 0] - x, self.path[:, 1] - y)))

    def _ahead(self, x: float, y: float) -> tuple[tuple[float, float], bool]:
        """The path point ``lookahead`` along the path from the vertex nearest to (x, y)."""
        path = self.path
        assert path is not None
        i = int(np.argmin(np.hypot(path[:, 0] - x, path[:, 1] - y)))
        left = self.lookahead
        for j in range(i, len(path) - 1):
            a, b = path[j], path[j + 1]
            seg = float(math.hypot(b[0] - a[0], b[1] - a[1]))
            if seg >= left and seg > 0:
                t = left / seg
                return (float(a[0] + t * (b[0] - a[0])), float(a[1] + t * (b[1] - a[1]))), False
            left -= seg
        return self.goal, True


class GuidedPolicy:
    """A learned policy as the local planner of a map guide: its observation's goal block is
    replaced by the sub-goal (distance and bearing, normalised as the observation does);
    everything else it sees, and its network, are unchanged.

    With no path to the goal the robot stops (v = 0, ω = 0) and ``no_path`` holds the
    planner's reason; the episode then runs out of time ("lost"). It plans again every step,
    unless the map alone has no path from where it stands (``unreachable``): then it stays
    stopped without planning, which is the same outcome at a fraction of the cost (each plan
    on a 30 m map takes tens of milliseconds).
    """

    def __init__(self, policy: NavigationPolicy, *, lookahead: float = LOOKAHEAD) -> None:
        self.policy = policy
        self.lookahead = lookahead
        self.guide: MapGuide | None = None
        self.no_path: str | None = None
        self._movebases: dict[int, Any] = {}  # per world: its costmaps (static, and the scans' marks)
        self._step = 0

    def reset(self, env: Any) -> None:
        from prsa_cli.planners.config import CostmapConfig, MoveBaseConfig
        from prsa_cli.planners.planner_policy import build_movebase

        base = env.unwrapped
        key = id(base.world)
        if key not in self._movebases:  # the map's costmap, inflated as MoveBase inflates it
            robot, dt = base.sim.robot, float(base.dt)
            # the costmap the guide was measured with (docs/safety.md), not MoveBase's ROS defaults
            costmap = CostmapConfig(
                inflation_radius=GUIDE_INFLATION_RADIUS, cost_scaling_factor=GUIDE_COST_SCALING
            )
            config = MoveBaseConfig(costmap=costmap)
            self._movebases[key] = build_movebase(config, base.world, robot, dt)
        self.movebase = self._movebases[key]
        self.movebase.layer.reset()  # a new episode: nothing seen yet
        goal = base.task.goal
        self.guide = MapGuide(
            self.movebase.static_costmap,
            (float(goal[0]), float(goal[1])),
            lookahead=self.lookahead,
            costmap_now=self.movebase.global_costmap,  # obstacles the LiDAR sees are planned around
        )
        self.no_path, self._step = None, 0
        self.unreachable = False  # the map alone has no path from where the robot stopped
        self.policy.reset(env)

    def act(self, obs: np.ndarray, env: Any) -> np.ndarray:
        from prsa_cli.env.kinematics import goal_state

        assert self.guide is not None, "call reset(env) before act()"
        base = env.unwrapped
        x, y, theta = base.sim.pose
        sim = base.sim
        self.movebase.layer.update((float(x), float(y), float(theta)), sim.ranges, sim.beam_angles,
                                   float(base.lidar.range_max))  # fmt: skip
        stop = np.array([-1.0, 0.0], dtype=np.float32)  # a_v = -1: v = v_min = 0; a_w = 0: no turn
        if self.unreachable:  # stopped where the map has no path: nothing can change that
            self._step += 1
            return stop
        try:
            sub = self.guide.subgoal(float(x), float(y), self._step)
        except NoPathError as exc:
            self.no_path = exc.reason
            self.unreachable = not self.guide.reachable_on_map(float(x), float(y))
            return stop
        finally:
            self._step += 1
        strategy = base.obs_strategy
        g = strategy.layout["goal"].start
        d, phi = goal_state(float(x), float(y), float(theta), sub.x, sub.y)
        seen = np.array(obs, dtype=np.float32, copy=True)
        seen[g] = min(d / strategy.config.goal_distance_max, 1.0)
        seen[g + 1] = phi / math.pi
        return np.asarray(self.policy.act(seen, env), dtype=np.float32)
