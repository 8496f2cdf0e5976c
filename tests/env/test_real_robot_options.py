"""The real robot of section 5.5 at evaluation: a 731-beam LiDAR, a 0.25 m/s speed cap, missions
as evaluation scenarios; and that none of it changes a spec hash when unused."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from prsa_cli.env.nav_env import MaplessNavEnv, nearest_beams
from prsa_cli.evaluation.episodes import make_env, run_scenario
from prsa_cli.experiments.spec import BuiltinWorld, Scenario, load_experiment

REPO = Path(__file__).resolve().parents[2]


def _config(name: str):
    return load_experiment(REPO / "experiments.toml", "table4", configurations=[name]).configurations[0]


def test_v_cap_caps_the_commanded_speed() -> None:
    env = MaplessNavEnv("senv0", v_cap=0.25, seed=0)
    env.reset(seed=0)
    speeds = []
    for _ in range(40):
        env.step(np.array([1.0, 0.0], dtype=np.float32))  # full speed ahead: 0.5 m/s uncapped
        speeds.append(env.sim.v)
    assert max(speeds) <= 0.25 + 1e-12 and max(speeds) > 0.2
    with pytest.raises(Exception, match="v_cap"):
        MaplessNavEnv("senv0", v_cap=0.0)


def test_nearest_beams_picks_the_closest_bearing() -> None:
    idx = nearest_beams(731, 190)
    assert idx[0] == 0 and idx[-1] == 730 and len(idx) == 190 and np.all(np.diff(idx) > 0)
    fov = math.radians(190.0)
    seen = np.linspace(-fov / 2, fov / 2, 190)
    sensor = np.linspace(-fov / 2, fov / 2, 731)
    assert np.max(np.abs(sensor[idx] - seen)) <= (fov / 730) / 2 + 1e-12


@pytest.mark.parametrize("name", ["prsa", "ln", "rec", "raw"])
def test_a_731_beam_lidar_keeps_the_observation_size(name: str) -> None:
    config = _config(name)
    trained = make_env(config, "senv1")
    robot = make_env(
        config, "senv1", scenario=Scenario(label="real", world=BuiltinWorld(name="senv1"), lidar_beams=731)
    )
    assert robot.lidar.n_beams == 731 and trained.lidar.n_beams == 190
    assert robot.observation_space.shape == trained.observation_space.shape
    obs, _ = robot.reset(seed=3)
    assert robot.observation_space.contains(obs)
    if name == "raw":  # Raw sees the nearest sensor beam of each training bearing
        np.testing.assert_array_equal(
            obs[:190], (robot.sim.ranges[nearest_beams(731, 190)] / 8.0).astype(np.float32)
        )


def test_a_mission_scenario_runs_its_legs() -> None:
    from prsa_cli.planners import make_planner
    from prsa_cli.planners.config import APFConfig
    from prsa_cli.simulator.catalog import load_world

    scenario = Scenario(label="loop", world=BuiltinWorld(name="senv1"),
                        waypoints=[(1, 1), (5, 1), (5, 5), (1, 1)], v_cap=0.25,
                        max_episode_steps=800)  # fmt: skip
    world = load_world("senv1")
    env = make_env(_config("prsa"), world, scenario=scenario)
    episodes = run_scenario(env, make_planner(APFConfig()), scenario, world, episodes=100, task_seed=0)
    assert [e.record.task_id for e in episodes] == [1, 2, 3]
    assert all(e.record.outcome == "success" for e in episodes)
    assert episodes[0].xy[0] == (1.0, 1.0)


def test_unused_fields_leave_the_spec_hash_alone() -> None:
    plain = Scenario(label="senv1", world=BuiltinWorld(name="senv1"))
    assert set(plain.model_dump()) == {"label", "world", "dynamic_speed"}
    assert "v_cap" in Scenario(label="x", world=BuiltinWorld(name="senv1"), v_cap=0.25).model_dump()
