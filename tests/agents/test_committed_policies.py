"""The trained policies committed in docs/models/ still load (weights only) and still score what
their `prsa eval` runs measured on the 100 fixed `train` tasks (docs/models/README.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from prsa_cli.agents import checkpoint as ckpt
from prsa_cli.agents.config import IRSACConfig, stored_config
from prsa_cli.agents.trainer import load_policy
from prsa_cli.env.nav_env import MaplessNavEnv
from prsa_cli.evaluation.episodes import fixed_tasks, run_tasks
from prsa_cli.simulator.catalog import load_world

MODELS = Path(__file__).resolve().parents[2] / "docs" / "models"
MEASURED_SR = {"table4-prsa-seed0.pt": 0.95, "table4-prsa-seed1.pt": 0.97, "table4-prsa-seed2.pt": 0.96}


def test_a_stored_config_loads_as_it_was_trained() -> None:
    payload = ckpt.load_checkpoint(MODELS / "table4-prsa-seed0.pt")
    assert "icm_batch_size" not in payload["agent_config"]  # written before the field existed
    config = stored_config(payload["agent_config"])
    assert isinstance(config, IRSACConfig)
    assert config.icm_batch_size is None  # the whole batch, as it was trained; not today's default
    assert config.batch_size == payload["agent_config"]["batch_size"] == 256


@pytest.mark.parametrize("name", sorted(MEASURED_SR))
def test_committed_policy_reloads_with_its_measured_success_rate(name: str) -> None:
    world = load_world("train")
    env = MaplessNavEnv(world=world, observation={"kind": "prsa"}, reward={"kind": "r1"}, seed=0)
    policy = load_policy(MODELS / name, env)
    episodes = run_tasks(env, policy, fixed_tasks(world, 100, 0), trajectories=False)
    sr = sum(e.record.outcome == "success" for e in episodes) / len(episodes)
    assert sr == pytest.approx(MEASURED_SR[name], abs=1e-9)
