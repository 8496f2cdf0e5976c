"""Sub-goal selection of the map guide: the look-ahead along the path, the end of the path,
re-planning on schedule and after a deviation, and no path (a clear outcome)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prsa_cli.planners.costmap import GridGeometry, make_costmap
from prsa_cli.planners.map_guide import MapGuide, NoPathError


def _room(wall: bool = False, closed: bool = False):
    """A 10 m × 10 m free grid at 0.05 m (origin at 0, 0); optionally a wall at x = 5 m with a
    gap at the top (``wall``), or without one (``closed``)."""
    occupied = np.zeros((200, 200), dtype=bool)
    if wall or closed:
        occupied[: (200 if closed else 160), 99:101] = True
    geometry = GridGeometry(resolution=0.05, origin=(0.0, 0.0), shape=(200, 200))
    return make_costmap(
        occupied, geometry, inscribed_radius=0.3, inflation_radius=0.6, cost_scaling_factor=5.0
    )


def test_the_subgoal_is_the_lookahead_along_a_straight_path() -> None:
    guide = MapGuide(_room(), goal=(9.0, 2.0), lookahead=1.5)
    sub = guide.subgoal(1.0, 2.0, step=0)
    assert sub.replanned and not sub.is_goal
    assert sub.x == pytest.approx(2.5, abs=0.08) and sub.y == pytest.approx(2.0, abs=0.08)
    assert not guide.subgoal(1.2, 2.0, step=1).replanned  # within the period and on the path


def test_the_end_of_the_path_gives_the_goal() -> None:
    guide = MapGuide(_room(), goal=(9.0, 2.0), lookahead=1.5)
    sub = guide.subgoal(8.2, 2.0, step=0)
    assert sub.is_goal and (sub.x, sub.y) == (9.0, 2.0)


def test_the_path_goes_around_a_wall_and_the_subgoal_follows_it() -> None:
    guide = MapGuide(_room(wall=True), goal=(8.0, 2.0), lookahead=1.5)
    sub = guide.subgoal(2.0, 2.0, step=0)
    assert guide.path is not None and guide.path[:, 1].max() > 8.0  # through the gap at the top
    assert sub.y > 2.0 + 0.5  # heads up towards the gap, not straight at the goal behind the wall
    length = float(np.sum(np.hypot(*np.diff(guide.path, axis=0).T)))
    assert length > 2 * 6.0  # far longer than the 6 m straight line


def test_replanning_on_schedule_and_after_a_deviation() -> None:
    guide = MapGuide(_room(), goal=(9.0, 2.0), replan_period=20, deviation=0.5)
    guide.subgoal(1.0, 2.0, step=0)
    assert not guide.subgoal(1.1, 2.1, step=5).replanned
    assert guide.subgoal(1.1, 3.0, step=6).replanned  # 1 m off the path
    assert not guide.subgoal(1.2, 3.0, step=7).replanned  # the new path starts where the robot is
    assert guide.subgoal(1.3, 3.0, step=26).replanned  # 20 steps after the last plan
    assert guide.replans == 3


def test_no_path_is_a_clear_outcome() -> None:
    guide = MapGuide(_room(closed=True), goal=(8.0, 2.0))
    with pytest.raises(NoPathError, match="unreachable"):
        guide.subgoal(2.0, 2.0, step=0)
    with pytest.raises(NoPathError, match="inside an obstacle"):
        MapGuide(_room(closed=True), goal=(5.0, 2.0)).subgoal(2.0, 2.0, step=0)
    with pytest.raises(ValueError):
        MapGuide(_room(), goal=(1.0, 1.0), lookahead=0.0)
    assert math.isfinite(MapGuide(_room(), goal=(9.0, 2.0)).lookahead)


def test_when_the_sensed_obstacles_close_every_way_the_map_alone_routes() -> None:
    """Marks (here: a closed wall the map does not have) that leave no path make the guide plan
    on the map alone, as move_base's recovery clears the obstacle layer; a map without a path
    stays a clear NoPathError, and reachable_on_map tells the two apart."""
    sensed = _room(closed=True)
    guide = MapGuide(_room(), goal=(8.0, 2.0), costmap_now=lambda: sensed)
    sub = guide.subgoal(2.0, 2.0, step=0)
    assert sub.replanned and guide.path is not None and guide.costmap is sensed
    assert guide.path[:, 1].max() < 2.5  # straight through, on the map's free space
    assert guide.reachable_on_map(2.0, 2.0)
    closed = MapGuide(_room(closed=True), goal=(8.0, 2.0), costmap_now=lambda: sensed)
    with pytest.raises(NoPathError, match="unreachable"):
        closed.subgoal(2.0, 2.0, step=0)
    assert not closed.reachable_on_map(2.0, 2.0)


class _Recorder:
    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def reset(self, env: object = None) -> None:
        self.seen.clear()

    def act(self, obs: np.ndarray, env: object = None) -> np.ndarray:
        self.seen.append(obs.copy())
        return np.array([0.0, 0.0], dtype=np.float32)


def test_the_guided_policy_sees_the_subgoal_and_nothing_else_changes() -> None:
    from prsa_cli.env.kinematics import goal_state
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.planners.map_guide import GuidedPolicy
    from prsa_cli.simulator.geometry import Pose, Task

    env = MaplessNavEnv("senv1", seed=0)
    task = Task(start=Pose(-5.0, 4.0, 0.0), goal=(-5.0, 0.0))  # straight down, through the partition wall
    obs, _ = env.reset(seed=0, options={"task": task})
    inner = _Recorder()
    guided = GuidedPolicy(inner, lookahead=1.5)
    guided.reset(env)
    guided.act(obs, env)
    seen = inner.seen[0]
    g = env.obs_strategy.layout["goal"].start
    assert guided.guide is not None and guided.guide.path is not None
    sub = guided.guide._ahead(-5.0, 4.0)[0]
    d, phi = goal_state(-5.0, 4.0, 0.0, *sub)
    assert seen[g] == pytest.approx(min(d / 10.0, 1.0), abs=1e-6) and seen[g + 1] == pytest.approx(
        phi / math.pi, abs=1e-6
    )
    assert seen[g] != pytest.approx(obs[g], abs=1e-3) or seen[g + 1] != pytest.approx(obs[g + 1], abs=1e-3)
    keep = np.ones(len(obs), dtype=bool)
    keep[g : g + 2] = False
    np.testing.assert_array_equal(
        seen[keep], obs[keep]
    )  # the scan, obstacle and velocity blocks as they were


def test_guide_on_the_command_line(tmp_path: object) -> None:
    import json
    from pathlib import Path

    from tests.cli.conftest import invoke
    from tests.deploy.test_onnx_policy import _policy_file

    tmp = Path(str(tmp_path))
    policy = str(_policy_file(tmp))
    args = [
        "mission",
        "senv1",
        "--waypoints",
        "-5,4;-5,0",
        "--policy",
        policy,
        "--guide",
        "map",
        "--no-return",
    ]
    doc = json.loads(invoke(*args, "--max-leg-steps", "60", "--out", str(tmp / "m.png"), "--json"))
    assert len(doc["legs"]) == 1
    out = invoke("eval", "--model", policy, "--envs", "senv1", "--episodes", "2", "--guide", "map")
    assert "senv1" in out
    assert "say map" in invoke("eval", "--model", policy, "--guide", "roads", code=2)


def test_a_walled_world_is_planned_inside_its_walls() -> None:
    # denv0 is enclosed by walls: a path round the end of a partition must not leave the world
    from prsa_cli.planners.config import MoveBaseConfig
    from prsa_cli.planners.global_planner import plan
    from prsa_cli.planners.planner_policy import build_movebase
    from prsa_cli.simulator.catalog import load_world
    from prsa_cli.simulator.robot import RobotConfig

    world = load_world("denv0")
    cfg = MoveBaseConfig()
    result = plan(build_movebase(cfg, world, RobotConfig(), 0.1).static_costmap, (5.2, 0.07), (5.4, -3.21),
                  cfg.global_planner)  # fmt: skip
    assert result.ok and result.path is not None
    assert result.path[:, 0].max() <= 6.0 - RobotConfig().radius  # inside the east wall, clear of it


def test_a_guided_robot_stopped_where_the_map_has_no_path_plans_no_more(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import prsa_cli.planners.map_guide as map_guide
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.planners.global_planner import plan as real_plan  # the function map_guide calls
    from prsa_cli.simulator.geometry import Pose, Task

    calls = []

    def counting_plan(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return real_plan(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(map_guide, "plan", counting_plan)
    env = MaplessNavEnv("senv1", seed=0)
    obs, _ = env.reset(seed=0, options={"task": Task(start=Pose(-5.0, 4.0, 0.0), goal=(40.0, 40.0))})
    guided = map_guide.GuidedPolicy(_Recorder())
    guided.reset(env)
    first = guided.act(obs, env)
    assert guided.no_path is not None and guided.unreachable
    assert first.tolist() == [-1.0, 0.0]  # v = 0, no turn
    planned = len(calls)
    for _ in range(5):
        assert guided.act(obs, env).tolist() == [-1.0, 0.0]
    assert len(calls) == planned  # nothing sensed can open a path the map does not have
