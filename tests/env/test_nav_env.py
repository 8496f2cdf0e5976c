"""MaplessNavEnv: API conformance, determinism, actions, episode end and info."""

from __future__ import annotations

import math
import warnings
from typing import Any, SupportsFloat, cast

import gymnasium
import numpy as np
import pytest

from prsa_cli.env.kinematics import action_to_velocity
from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.env.nav_env import InvalidActionError, MaplessNavEnv
from prsa_cli.env.registration import ENV_ID
from prsa_cli.errors import InputError
from prsa_cli.simulator import Box, Pose, Region, StaticShape, Task, WorldSpec, load_world

INFO_KEYS = {
    "outcome",
    "d_goal",
    "phi_goal",
    "d_min",
    "d_min_bearing",
    "risk_index",
    "risk_total",
    "reward_components",
    "path_length",
    "steps",
    "time",
    "is_success",
}


@pytest.fixture(scope="module")
def env() -> MaplessNavEnv:
    return MaplessNavEnv("senv2", seed=3)


def open_room(size: float = 10.0, obstacles: tuple[StaticShape, ...] = ()) -> WorldSpec:
    """A walled square room with optional static boxes, for hand-made tasks."""
    return WorldSpec(
        name="room",
        bounds=(0.0, 0.0, size, size),
        walls=True,
        obstacles=obstacles,
        dynamic=(),
        spawn_regions=(Region(1.0, 1.0, size - 1.0, size - 1.0),),
        goal_regions=(Region(1.0, 1.0, size - 1.0, size - 1.0),),
        source="test",
    )


# ------------------------------------------------------------------------- conformance


def test_gymnasium_env_checker_passes_with_warnings_as_errors():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for observation, reward in (("prsa", "r1"), ("raw", "r3"), ("rec", "sacsp")):
            # made through gymnasium.make so the checker can also try the render modes
            env = gymnasium.make(ENV_ID, world="senv1", observation=observation, reward=reward)
            check_env(env.unwrapped, skip_render_check=False)


def test_stable_baselines3_env_checker_passes_with_warnings_as_errors():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(MaplessNavEnv("senv2", "prsa", "r1"), warn=True)


def test_registered_and_made_through_gymnasium():
    env = gymnasium.make(ENV_ID, world="senv0", observation="ln", reward="r2")
    obs, info = env.reset(seed=0)
    assert obs.shape == (42,) and cast(MaplessNavEnv, env.unwrapped).obs_strategy.kind == "ln"
    assert set(info) >= INFO_KEYS
    env.close()


def test_sync_and_async_vector_envs_run_unchanged():
    from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv

    fns = [lambda: MaplessNavEnv("senv2", max_episode_steps=20) for _ in range(2)]
    for vec_cls in (SyncVectorEnv, AsyncVectorEnv):
        vec = vec_cls(fns)
        try:
            obs, _ = vec.reset(seed=[1, 2])
            assert obs.shape == (2, 44) and obs.dtype == np.float32
            dones = 0
            for _ in range(25):  # crosses T_max = 20: autoreset
                obs, reward, terminated, truncated, info = vec.step(np.zeros((2, 2), np.float32))
                assert reward.dtype == np.float64 and obs.shape == (2, 44)
                dones += int(np.sum(terminated | truncated))
            assert dones >= 2
            assert "risk_index" in info and "reward_components" in info
        finally:
            vec.close()


def test_types_are_what_sb3_expects(env):
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert env.observation_space.contains(obs)
    assert set(info) == INFO_KEYS
    assert all(type(v) is float for v in info["reward_components"].values())


# -------------------------------------------------------------------------- determinism


def rollout(
    seed: int, steps: int = 50, **kwargs
) -> tuple[list[bytes], list[SupportsFloat], list[tuple[float, ...]]]:
    env = MaplessNavEnv("denv0", lidar_noise=0.02, dynamic_speed=0.2, **kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    observations, rewards, poses = [obs.tobytes()], [], [tuple(env.sim.pose)]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        observations.append(obs.tobytes())
        rewards.append(reward)
        poses.append(tuple(env.sim.pose))
        if terminated or truncated:
            obs, _ = env.reset()
            observations.append(obs.tobytes())
    return observations, rewards, poses


def test_a_50_step_rollout_is_bit_identical_for_the_same_seed():
    first, second = rollout(7), rollout(7)
    assert first == second  # bytes of every observation, every reward, every pose
    assert rollout(8)[0] != first[0]


def test_the_constructor_seed_seeds_the_first_reset():
    a = MaplessNavEnv("senv1", seed=11)
    b = MaplessNavEnv("senv1")
    obs_a, _ = a.reset()
    obs_b, _ = b.reset(seed=11)
    assert obs_a.tobytes() == obs_b.tobytes() and a.task == b.task
    assert a.reset()[0].tobytes() != obs_a.tobytes()  # later resets draw new tasks


def test_sensor_noise_does_not_change_the_task_sequence():
    quiet = MaplessNavEnv("senv1")
    noisy = MaplessNavEnv("senv1", lidar_noise=0.05)
    quiet.reset(seed=5)
    noisy.reset(seed=5)
    tasks = [(quiet.task, noisy.task)]
    for _ in range(3):
        quiet.reset()
        noisy.reset()
        tasks.append((quiet.task, noisy.task))
    assert all(q == n for q, n in tasks)


# ------------------------------------------------------------------------------ actions


def test_actions_map_by_eq_13():
    assert action_to_velocity(-1.0, -1.0, 0.0, 0.5, 0.8) == (0.0, -0.8)
    assert action_to_velocity(1.0, 1.0, 0.0, 0.5, 0.8) == (0.5, 0.8)
    assert action_to_velocity(0.0, 0.0, 0.0, 0.5, 0.8) == (0.25, 0.0)
    v, w = action_to_velocity(0.5, -0.25, 0.0, 0.5, 0.8)
    assert v == pytest.approx(0.375) and w == pytest.approx(-0.2)


def test_the_robot_moves_as_commanded():
    env = MaplessNavEnv(open_room(), seed=0)
    env.reset(options={"task": Task(Pose(2.0, 5.0, 0.0), (8.0, 5.0))})
    obs, _, _, _, info = env.step(np.array([1.0, 0.0], np.float32))  # 0.5 m/s straight ahead
    assert env.sim.pose.x == pytest.approx(2.05) and env.sim.pose.y == pytest.approx(5.0)
    assert info["path_length"] == pytest.approx(0.05)
    assert info["d_goal"] == pytest.approx(5.95)
    assert obs[-2:] == pytest.approx([1.0, 0.0])  # v / v_max, w / w_max


def test_actions_outside_the_box_are_clipped():
    a = MaplessNavEnv(open_room(), seed=0)
    b = MaplessNavEnv(open_room(), seed=0)
    task = Task(Pose(2.0, 5.0, 0.0), (8.0, 5.0))
    a.reset(options={"task": task})
    b.reset(options={"task": task})
    out_a = a.step(np.array([7.0, -3.0], np.float32))
    out_b = b.step(np.array([1.0, -1.0], np.float32))
    assert out_a[0].tobytes() == out_b[0].tobytes() and out_a[1] == out_b[1]
    assert a.sim.w == pytest.approx(-0.8)


@pytest.mark.parametrize("bad", [[math.nan, 0.0], [0.0, math.inf], [0.1], [[0.1, 0.2]], "go"])
def test_a_bad_action_raises_and_leaves_the_state_untouched(bad):
    env = MaplessNavEnv(open_room(), seed=0)
    env.reset(options={"task": Task(Pose(2.0, 5.0, 0.0), (8.0, 5.0))})
    env.step(np.array([0.5, 0.1], np.float32))
    before = (env.sim.pose, env.sim.time, env._steps, env._path, env._risk_total, env.sim.ranges.copy())
    with pytest.raises(InvalidActionError) as exc:
        action: Any = np.array(bad) if not isinstance(bad, str) else bad  # deliberately not a valid action
        env.step(action)
    assert isinstance(exc.value, ValueError) and isinstance(exc.value, InputError)
    assert "action" in exc.value.message
    after = (env.sim.pose, env.sim.time, env._steps, env._path, env._risk_total)
    assert after == before[:5] and np.array_equal(env.sim.ranges, before[5])
    _, _, terminated, truncated, info = env.step(np.array([0.5, 0.0], np.float32))  # goes on
    assert info["steps"] == 2 and not terminated and not truncated


# ---------------------------------------------------------------------------- episodes


def test_success_terminates_with_the_terminal_reward():
    env = MaplessNavEnv(open_room(), seed=0, goal_radius=0.3)
    env.reset(options={"task": Task(Pose(5.0, 5.0, 0.0), (5.49, 5.0)), "task_id": 4})
    outcomes = []
    for _ in range(10):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        outcomes.append(info["outcome"])
        if terminated:
            break
    # 0.05 m per step: d_g = 0.49 − 0.05·k <= 0.3 first at k = 4 (0.29; no float tie)
    assert outcomes == ["running"] * 3 + ["success"]
    assert terminated and not truncated and reward == 100.0 and info["is_success"]
    record = info["episode_record"]
    assert isinstance(record, EpisodeRecord)
    assert (record.outcome, record.steps, record.task_id, record.world) == ("success", 4, 4, "room")
    assert record.path_length == pytest.approx(0.2) and record.time == pytest.approx(0.4)
    assert record.score == pytest.approx(1.0 - 0.2 / (500 * 0.1 * 0.5))  # eq. (26)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(2, np.float32))


def test_collision_terminates_and_scores_100_risk():
    # a box whose face is 0.595 m ahead of the robot centre (no float tie at 0.35 m)
    world = open_room(obstacles=(Box((6.595, 5.0), (1.0, 1.0)),))
    env = MaplessNavEnv(world, seed=0)
    env.reset(options={"task": Task(Pose(5.5, 5.0, 0.0), (5.5, 8.0))})
    risks, steps = [], 0
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        steps += 1
        risks.append(info["risk_index"])
        if terminated or truncated:
            break
    assert info["outcome"] == "collision" and terminated and not truncated and reward == -100.0
    assert info["d_min"] <= 0.35 and risks[-1] == 100.0
    # d_o = 0.545, 0.495, 0.445, 0.395 before the crash: R_I = (d_o − 0.6)/(0.35 − 0.6)
    assert risks[:-1] == pytest.approx([0.22, 0.42, 0.62, 0.82])
    assert info["episode_record"].risk_total == pytest.approx(102.08)


def test_time_limit_is_a_truncation_called_lost():
    env = MaplessNavEnv(open_room(), seed=0, max_episode_steps=5)
    env.reset(options={"task": Task(Pose(2.0, 5.0, 0.0), (8.0, 5.0))})
    for k in range(5):
        _, reward, terminated, truncated, info = env.step(np.array([-1.0, 0.0], np.float32))
        assert not terminated
        assert truncated == (k == 4)
    assert info["outcome"] == "lost" and info["episode_record"].outcome == "lost"
    assert info["episode_record"].score == -1.0 and reward != -100.0


def test_reward_components_reach_info_and_sum_to_the_reward(env):
    env.reset(seed=1)
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        parts = info["reward_components"]
        terms = ("close", "penalty", "adaptive", "success", "collision")
        assert reward == pytest.approx(sum(parts[k] for k in terms))
        if terminated or truncated:
            break


def test_options_task_is_used_and_checked():
    env = MaplessNavEnv("senv0")
    task = Task(Pose(3.0, 3.0, 0.5), (9.0, 9.0))
    env.reset(seed=0, options={"task": task})
    assert env.task == task and env.sim.pose == Pose(3.0, 3.0, 0.5)
    with pytest.raises(InputError, match=r"options\.task"):
        env.reset(options={"task": (1, 2)})


def test_the_physics_world_is_rebuilt_on_reset(env):
    env.reset(seed=0)
    space = env.sim.space
    env.reset(seed=0)
    assert env.sim.space is not space


def test_render_returns_an_rgb_image():
    env = MaplessNavEnv("senv2", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"observation": "lidar"}, "observation"),
        ({"observation": {"kind": "prsa", "eta": 2.0}}, "observation.eta"),
        ({"reward": {"kind": "r1", "d_risk": 1.5, "d_safe": 1.0}}, "reward"),
        ({"reward": "r9"}, "reward"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"goal_radius": -0.1}, "goal_radius"),
        ({"lidar_noise": -1.0}, "lidar_noise"),
        ({"dynamic_speed": -0.2}, "dynamic_speed"),
        ({"risk_distance": 0.3}, "risk_distance"),
        ({"render_mode": "human"}, "render_mode"),
        ({"world": "senv9"}, None),
    ],
)
def test_bad_arguments_fail_before_any_episode(kwargs, field):
    with pytest.raises(InputError) as exc:
        MaplessNavEnv(**kwargs)
    if field is not None:
        assert f"'{field}'" in exc.value.message


def test_world_files_and_specs_are_accepted(tmp_path):
    world = load_world("senv0")
    assert MaplessNavEnv(world).world is world


def test_a_restored_generator_survives_the_next_reset():
    """Exact resume: a checkpoint restores np_random; reset(seed=None) must not re-seed it."""
    first = MaplessNavEnv("train", seed=5)
    first.reset()
    first.reset()
    state = first.np_random.bit_generator.state
    resumed = MaplessNavEnv("train", seed=5)  # a new process: constructed, never reset
    generator = np.random.Generator(np.random.PCG64())
    generator.bit_generator.state = state
    resumed.np_random = generator
    obs_first, _ = first.reset()
    obs_resumed, _ = resumed.reset()
    assert np.array_equal(obs_first, obs_resumed)
    assert first.task == resumed.task
