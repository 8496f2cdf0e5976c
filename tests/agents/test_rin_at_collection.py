"""IRSAC with ``intrinsic_at="collection"``: r_in stored once per transition, from the ICM as it
was when the transition was stored (a documented deviation; the default, "update", is the paper's).

Checked here: the stored r_in against eq. (22) worked in float64 from a snapshot of the ICM taken
at each ``buffer.add``; the update's use of it (critics and actor exactly as SAC's on r_ex + r_in,
the ICM's step on its first ``icm_batch_size`` rows only); the buffer's unscored rows; per-seed
determinism; exact resume (N + N == 2N) with unscored rows in the checkpoint; the default leaving
every spec hash as it was.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from prsa_cli.agents.buffer import IntrinsicReplayBuffer, ReplayBatch, ReplayBuffer
from prsa_cli.agents.config import IRSACConfig, SACConfig, stored_config
from prsa_cli.agents.icm import icm_loss
from prsa_cli.agents.sac import SAC
from prsa_cli.agents.trainer import Trainer, spec_hash_of
from tests.agents.reference import mlp_np, np_params, t64
from tests.agents.test_trainer import SMALL, Recorder, _assert_same_state
from tests.agents.toy_env import ToyEnv

ICM_SMALL: dict[str, Any] = {"icm_feature_hidden": (16, 8), "icm_feature_dim": 4, "icm_batch_size": 3}
COLLECT = IRSACConfig(**SMALL, **ICM_SMALL, intrinsic_at="collection")


def _r_in_np(icm_params: dict[str, np.ndarray], lam: float, obs: Any, act: Any, next_obs: Any) -> Any:
    """eq. (22) in float64: λ/2·‖φ̂_{t+1} - φ_{t+1}‖², φ̂_{t+1} = forward(φ_t, a_t)."""
    n_feature = sum(1 for k in icm_params if k.startswith("feature.") and k.endswith(".weight"))
    phi = mlp_np(icm_params, "feature.", np.asarray(obs, np.float64), n_feature)
    phi_next = mlp_np(icm_params, "feature.", np.asarray(next_obs, np.float64), n_feature)
    phi_next_hat = mlp_np(
        icm_params, "forward_model.", np.concatenate([phi, np.asarray(act, np.float64)], axis=1), 2
    )
    return lam / 2 * ((phi_next - phi_next_hat) ** 2).sum(axis=1)


# ---- the config ------------------------------------------------------------------------------


def test_the_default_leaves_the_dump_and_the_hash_as_before_and_collection_changes_them() -> None:
    env = ToyEnv()
    obs_space, act_space = env.observation_space, env.action_space
    assert isinstance(obs_space, gym.spaces.Box) and isinstance(act_space, gym.spaces.Box)
    default, update = IRSACConfig(), IRSACConfig(intrinsic_at="update")
    assert default.intrinsic_at == "update" and "intrinsic_at" not in default.model_dump(mode="json")
    assert spec_hash_of(default, obs_space, act_space) == spec_hash_of(update, obs_space, act_space)
    collect = IRSACConfig(intrinsic_at="collection")
    assert collect.model_dump(mode="json")["intrinsic_at"] == "collection"
    assert spec_hash_of(collect, obs_space, act_space) != spec_hash_of(default, obs_space, act_space)
    # a checkpoint stores the dump: a config without the field was trained at update time
    assert stored_config(default.model_dump(mode="json")).intrinsic_at == "update"  # type: ignore[union-attr]
    assert stored_config(collect.model_dump(mode="json")) == collect


# ---- the buffer ------------------------------------------------------------------------------


def _fill(buffer: ReplayBuffer, n: int, start: int = 0) -> None:
    for i in range(start, start + n):
        row = np.full(buffer.obs_dim, i, np.float32)
        buffer.add(row, np.zeros(buffer.act_dim, np.float32), float(i), row + 1, False, False)


def test_the_unscored_rows_are_the_newest_across_the_ring_and_sampling_waits_for_them() -> None:
    buffer = IntrinsicReplayBuffer(obs_dim=2, act_dim=1, capacity=5, seed=0)
    _fill(buffer, 4)
    np.testing.assert_array_equal(buffer.unscored_rows(), [0, 1, 2, 3])
    with pytest.raises(ValueError, match="no r_in yet"):
        buffer.sample(2)
    with pytest.raises(ValueError, match="exactly the rows"):
        buffer.store_intrinsic(np.array([0, 1], np.int64), np.zeros(2, np.float32))
    buffer.store_intrinsic(buffer.unscored_rows(), np.array([10, 11, 12, 13], np.float32))
    _fill(buffer, 3, start=4)  # rows 4, 0, 1: the ring wraps
    rows = buffer.unscored_rows()
    np.testing.assert_array_equal(rows, [4, 0, 1])
    np.testing.assert_array_equal(buffer.rewards[rows], [4, 5, 6])  # oldest first
    buffer.store_intrinsic(rows, np.array([14, 15, 16], np.float32))
    np.testing.assert_array_equal(buffer.intrinsic_rewards, [15, 16, 12, 13, 14])
    batch = buffer.sample(64)
    assert batch.intrinsic_rewards is not None  # each row's r_in travels with its r_ex
    np.testing.assert_array_equal(batch.intrinsic_rewards.numpy(), batch.rewards.numpy() + 10)
    _fill(buffer, 12, start=7)  # more rows than the capacity since the last scoring
    np.testing.assert_array_equal(np.sort(buffer.unscored_rows()), np.arange(5))
    assert buffer.nbytes == ReplayBuffer(2, 1, 5, 0).nbytes + 5 * 4


def test_the_buffer_state_carries_the_r_in_and_the_unscored_count() -> None:
    buffer = IntrinsicReplayBuffer(obs_dim=2, act_dim=1, capacity=8, seed=3)
    _fill(buffer, 5)
    buffer.store_intrinsic(buffer.unscored_rows(), (np.arange(5) / 7).astype(np.float32))
    _fill(buffer, 2, start=5)
    restored = IntrinsicReplayBuffer(obs_dim=2, act_dim=1, capacity=8, seed=99)
    restored.load_state_dict(copy.deepcopy(buffer.state_dict()))
    np.testing.assert_array_equal(restored.intrinsic_rewards, buffer.intrinsic_rewards)
    np.testing.assert_array_equal(restored.unscored_rows(), [5, 6])
    for each in (buffer, restored):
        each.store_intrinsic(each.unscored_rows(), np.ones(2, np.float32))
    for x, y in zip(buffer.sample(16), restored.sample(16), strict=True):
        assert x is not None and y is not None and torch.equal(x, y)


# ---- the update ------------------------------------------------------------------------------


def test_the_update_adds_the_stored_r_in_and_steps_the_icm_on_its_first_rows_only() -> None:
    """Critics and actor move exactly as SAC's do on r_ex + stored r_in (the ICM step draws
    nothing), and the ICM exactly as one step on its losses over the first k rows alone."""
    B, OBS, ACT, k = 6, 4, 2, 3
    shared: dict[str, Any] = {"actor_hidden": (8,), "critic_hidden": (8,), "batch_size": B, "buffer_size": 10}
    cfg = IRSACConfig(
        **shared, icm_feature_hidden=(5,), icm_feature_dim=3, icm_batch_size=k, intrinsic_at="collection"
    )
    torch.manual_seed(1)
    agent = SAC(cfg, OBS, ACT, seed=2)
    torch.manual_seed(1)
    sac = SAC(SACConfig(**shared), OBS, ACT, seed=2)
    rng = np.random.default_rng(3)
    obs, next_obs = t64(rng.standard_normal((B, OBS))), t64(rng.standard_normal((B, OBS)))
    act, r_ex, r_in = t64(rng.uniform(-1, 1, (B, ACT))), t64(rng.standard_normal(B)), t64(rng.random(B))
    assert isinstance(agent.make_buffer(10, 0), IntrinsicReplayBuffer)
    batch = ReplayBatch(
        obs, act, r_ex, next_obs, torch.zeros(B), torch.full((B,), 0.99), torch.ones(B), torch.arange(B), r_in
    )
    assert agent.icm is not None and agent.icm_opt is not None
    icm_alone, opt_alone = copy.deepcopy((agent.icm, agent.icm_opt))  # one copy: opt_alone steps icm_alone

    metrics = agent.update(batch, 0)
    sac.update(batch._replace(rewards=r_ex + r_in, intrinsic_rewards=None), 0)

    assert float(metrics["charts/intrinsic_reward"]) == float(r_in.mean())
    for name in ("actor", "critic", "critic_target"):
        for (key, p), q in zip(
            agent.modules[name].state_dict().items(), sac.modules[name].state_dict().values(), strict=True
        ):
            assert torch.equal(p, q), f"{name}.{key}"
    loss_alone = icm_loss(icm_alone.terms(obs[:k], act[:k], next_obs[:k]), cfg.icm_sigma)[0]
    opt_alone.zero_grad(set_to_none=True)
    loss_alone.backward()  # type: ignore[no-untyped-call]  # torch: Tensor.backward is unannotated
    opt_alone.step()
    assert float(metrics["losses/icm"]) == float(loss_alone.detach())
    for (key, p), q in zip(agent.icm.state_dict().items(), icm_alone.state_dict().values(), strict=True):
        assert torch.equal(p, q), f"icm.{key}"
    with pytest.raises(ValueError, match="intrinsic_rewards"):
        agent.update(batch._replace(intrinsic_rewards=None), 1)


# ---- in the trainer --------------------------------------------------------------------------


def test_each_stored_r_in_is_eq_22_of_the_icm_when_its_transition_was_stored() -> None:
    """A snapshot of the ICM at every ``buffer.add``; r_in worked from it in float64."""
    cfg = COLLECT.model_copy(update={"train_every": 3})
    trainer = Trainer(ToyEnv, cfg, seed=5, total_steps=100)
    buffer, icm = trainer.buffer, trainer.agent.modules["icm"]
    assert isinstance(buffer, IntrinsicReplayBuffer)
    snapshots: dict[int, dict[str, np.ndarray]] = {}
    add = buffer.add

    def add_and_snapshot(*args: Any) -> None:
        snapshots[buffer.pos] = np_params(icm)
        add(*args)

    buffer.add = add_and_snapshot  # type: ignore[method-assign,assignment]
    trainer.run()
    assert buffer.size == 100 and trainer.n_updates > 20
    unscored = set(buffer.unscored_rows().tolist())
    assert unscored == {99}  # stored after the last update (step 99 is the last multiple of 3)
    rows = [i for i in range(100) if i not in unscored]
    expected = np.array(
        [
            _r_in_np(snapshots[i], cfg.icm_lambda, buffer.obs[i : i + 1], buffer.actions[i : i + 1],
                     buffer.next_obs[i : i + 1])[0]
            for i in rows
        ]
    )  # fmt: skip
    np.testing.assert_allclose(buffer.intrinsic_rewards[rows], expected, rtol=1e-5, atol=1e-9)
    # the ICM did learn meanwhile, so r_in from today's ICM would be another number
    now = _r_in_np(
        np_params(icm), cfg.icm_lambda, buffer.obs[rows], buffer.actions[rows], buffer.next_obs[rows]
    )
    assert np.abs(now - expected).max() > 100 * np.abs(buffer.intrinsic_rewards[rows] - expected).max()
    assert len({snapshots[i]["forward_model.0.weight"].tobytes() for i in rows}) > 20


def test_same_seed_same_run_other_seed_differs() -> None:
    runs = []
    for seed in (3, 3, 4):
        rec = Recorder()
        trainer = Trainer(ToyEnv, COLLECT, seed=seed, total_steps=80, callbacks=[rec])
        trainer.run()
        assert isinstance(trainer.buffer, IntrinsicReplayBuffer)
        runs.append((rec, trainer.buffer.intrinsic_rewards.copy()))
    (a, r_a), (b, r_b), (c, r_c) = runs
    assert a.metrics and a.metrics == b.metrics and a.returns == b.returns
    np.testing.assert_array_equal(r_a, r_b)
    assert a.returns != c.returns and not np.array_equal(r_a, r_c)


@pytest.mark.parametrize(
    ("n", "overrides"),
    [(50, {"train_every": 4}), (30, {"learning_starts": 40})],
    ids=["unscored-rows-at-the-checkpoint", "checkpoint-before-learning-starts"],
)
def test_resume_n_plus_n_equals_2n_bit_for_bit(tmp_path: Path, n: int, overrides: dict[str, int]) -> None:
    cfg = COLLECT.model_copy(update=overrides)
    rec_full = Recorder()
    full = Trainer(ToyEnv, cfg, seed=0, total_steps=2 * n, callbacks=[rec_full])
    full.run()

    rec_split = Recorder()
    first = Trainer(ToyEnv, cfg, seed=0, total_steps=n, checkpoint_dir=tmp_path, callbacks=[rec_split])
    assert first.run().last_checkpoint is not None
    assert isinstance(first.buffer, IntrinsicReplayBuffer) and first.buffer.unscored > 0
    second = Trainer(ToyEnv, cfg, seed=0, total_steps=2 * n, callbacks=[rec_split])
    assert second.load_checkpoint(tmp_path) is True
    assert isinstance(second.buffer, IntrinsicReplayBuffer)
    assert second.buffer.unscored == first.buffer.unscored
    second.run()

    _assert_same_state(full, second)
    assert isinstance(full.buffer, IntrinsicReplayBuffer)
    np.testing.assert_array_equal(full.buffer.intrinsic_rewards, second.buffer.intrinsic_rewards)
    assert full.buffer.unscored == second.buffer.unscored
    assert rec_full.returns == rec_split.returns
    assert rec_full.metrics == rec_split.metrics and rec_full.metrics
