"""A policy written before ``icm_batch_size`` existed still loads (weights only) with the config it
was trained with, and still scores what its ``prsa eval`` run measured on the 100 fixed ``train`` tasks.

The fixture is the actor of run ``fc9cb560`` (the acceptance round of ``c800f42``: batch 256,
lr 3e-4, full-batch ICM; docs/ledger.md), seed 0, which scored SR 95 % on those tasks; it is
the policy part (``checkpoint.policy_only``) of the checkpoint that round committed.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from prsa_cli.agents import checkpoint as ckpt
from prsa_cli.agents.config import IRSACConfig, stored_config
from prsa_cli.agents.trainer import load_policy
from prsa_cli.env.nav_env import MaplessNavEnv
from prsa_cli.evaluation.episodes import fixed_tasks, run_tasks
from prsa_cli.simulator.catalog import load_world

OLD_POLICY = Path(__file__).resolve().parent / "data" / "irsac_before_icm_batch_size.pt"
MEASURED_SR = 0.95  # its prsa eval run on train's 100 fixed tasks


def test_a_stored_config_loads_as_it_was_trained() -> None:
    payload = ckpt.load_checkpoint(OLD_POLICY)
    assert "icm_batch_size" not in payload["agent_config"]  # written before the field existed
    config = stored_config(payload["agent_config"])
    assert isinstance(config, IRSACConfig)
    assert config.icm_batch_size is None  # the whole batch, as it was trained; not today's default
    assert config.batch_size == payload["agent_config"]["batch_size"] == 256


@pytest.mark.slow
def test_the_old_policy_reloads_with_its_measured_success_rate() -> None:
    world = load_world("train")
    env = MaplessNavEnv(world=world, observation={"kind": "prsa"}, reward={"kind": "r1"}, seed=0)
    policy = load_policy(OLD_POLICY, env)
    episodes = run_tasks(env, policy, fixed_tasks(world, 100, 0), trajectories=False)
    sr = sum(e.record.outcome == "success" for e in episodes) / len(episodes)
    assert sr == pytest.approx(MEASURED_SR, abs=1e-9)
