"""The planners through the real env and the Policy contract.

* senv0 (empty room): both planners reach the goal on every evaluation task.
* A U-shaped trap built as a WorldSpec: APF ends "lost" inside the U, MoveBase goes round.
* A goal inside an obstacle: MoveBase gives up at once with a clear reason, no exception.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
import pytest

import prsa_cli.env.nav_env as nav_env
import prsa_cli.simulator.geometry as geometry
import prsa_cli.simulator.tasks as tasks_mod
from prsa_cli.planners import make_planner
from prsa_cli.planners.config import APFConfig, MoveBaseConfig
from prsa_cli.planners.planner_policy import APFPolicy, MoveBasePolicy
from prsa_cli.planners.rollout import Episode, rollout

MaplessNavEnv = nav_env.MaplessNavEnv
Box, Pose, Task, WorldSpec, Region = (
    geometry.Box, geometry.Pose, geometry.Task, geometry.WorldSpec, geometry.Region
)  # fmt: skip


class Checked:
    """Wraps a policy and checks every action against the Policy contract."""

    def __init__(self, policy: APFPolicy | MoveBasePolicy) -> None:
        self.policy = policy

    def __getattr__(self, name):
        return getattr(self.policy, name)

    def reset(self, env):
        self.policy.reset(env)

    def act(self, obs, env):
        action = self.policy.act(obs, env)
        assert action.shape == (2,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        return action


def run_episode(env, policy, task) -> tuple[str, Episode]:
    episode = rollout(env, Checked(policy), task)
    return ("no_path" if episode.gave_up else episode.outcome), episode


def u_trap_world() -> geometry.WorldSpec:
    # 10 x 10 m room; a U (0.2 m walls) open towards the start at x = 4, the goal behind its bottom
    u = (
        Box((5.5, 3.1), (3.0, 0.2)),
        Box((5.5, 6.9), (3.0, 0.2)),
        Box((6.9, 5.0), (0.2, 4.0)),
    )
    return WorldSpec(name="u_trap", bounds=(0.0, 0.0, 10.0, 10.0), walls=True, obstacles=u)


@pytest.fixture(scope="module")
def senv0_tasks():
    env = MaplessNavEnv("senv0", max_episode_steps=500)
    return env, tasks_mod.evaluation_tasks(env.world)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["apf", "movebase"])
def test_both_planners_reach_every_goal_in_senv0(senv0_tasks, kind):
    env, tasks = senv0_tasks
    policy = make_planner(APFConfig() if kind == "apf" else MoveBaseConfig())
    outcomes = [run_episode(env, policy, task)[0] for task in tasks]
    failed = [(k, o) for k, o in enumerate(outcomes) if o != "success"]
    assert not failed, f"{kind}: {len(failed)} of {len(tasks)} tasks failed: {failed[:10]}"


def test_u_trap_leaves_apf_lost_while_movebase_escapes():
    env = MaplessNavEnv(u_trap_world(), max_episode_steps=600)
    task = Task(Pose(2.0, 5.0, 0.0), (8.5, 5.0))
    outcome, episode = run_episode(env, make_planner(APFConfig()), task)
    assert outcome == "lost" and episode.steps == 600
    x, y, _ = cast(MaplessNavEnv, env.unwrapped).sim.pose
    assert 4.0 < x < 6.8 and 3.2 < y < 6.8, "APF should be stuck inside the U"
    outcome, episode = run_episode(env, make_planner(MoveBaseConfig()), task)
    assert outcome == "success", episode


def test_goal_inside_an_obstacle_is_a_clear_no_path_through_the_env():
    world = WorldSpec(
        name="box", bounds=(0.0, 0.0, 8.0, 8.0), walls=True, obstacles=(Box((6.0, 6.0), (1.0, 1.0)),)
    )
    env = MaplessNavEnv(world, max_episode_steps=100)
    policy = make_planner(MoveBaseConfig())
    outcome, episode = run_episode(env, policy, Task(Pose(1.0, 1.0, 0.0), (6.0, 6.0)))
    assert outcome == "no_path" and episode.steps == 1 and episode.outcome == "lost"
    assert episode.reason is not None and "inside an obstacle" in episode.reason
    # the stop it commands after giving up is a valid action: v = 0, w = 0
    np.testing.assert_allclose(policy.act(np.zeros(44, dtype=np.float32), env), [-1.0, 0.0])


def test_policies_reset_per_episode_and_reuse_the_static_costmap():
    env = MaplessNavEnv("senv0", max_episode_steps=30)
    policy = make_planner(MoveBaseConfig())
    tasks = tasks_mod.evaluation_tasks(env.world, n=2)
    assert isinstance(policy, MoveBasePolicy)
    run_episode(env, policy, tasks[0])
    stack = policy.stack
    assert stack is not None
    run_episode(env, policy, tasks[1])
    assert policy.stack is stack and stack.goal == pytest.approx(tasks[1].goal)
    assert math.isfinite(stack.time)


def test_run_tasks_records_the_give_up_as_the_failure_kind():
    # the evaluation loop (prsa eval's) runs a given-up MoveBase on to T_max: "lost", kind "give-up",
    # where a reachable goal in the same world is a success with no kind
    from prsa_cli.evaluation.episodes import run_tasks

    world = WorldSpec(
        name="box", bounds=(0.0, 0.0, 8.0, 8.0), walls=True, obstacles=(Box((6.0, 6.0), (1.0, 1.0)),)
    )
    env = MaplessNavEnv(world, max_episode_steps=100)
    tasks = [Task(Pose(1.0, 1.0, 0.0), (6.0, 6.0)), Task(Pose(1.0, 1.0, 0.0), (3.0, 1.0))]
    episodes = run_tasks(env, make_planner(MoveBaseConfig()), tasks, trajectories=False)
    kinds = [(e.record.outcome, e.record.failure) for e in episodes]
    assert kinds == [("lost", "give-up"), ("success", None)]
    assert episodes[0].record.steps == 100 and episodes[0].note is not None
