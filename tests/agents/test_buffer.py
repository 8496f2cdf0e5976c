"""Replay buffers: truncation vs termination, n-step returns, prioritized sampling, state."""

from __future__ import annotations

import numpy as np
import pytest

from prsa_cli.agents.buffer import PrioritizedReplayBuffer, ReplayBuffer, add_random_transitions


def _fill(
    buf: ReplayBuffer, rewards: list[float], terminated_at: int | None, truncated_at: int | None
) -> None:
    for t, r in enumerate(rewards):
        buf.add(
            np.full(2, t), np.full(1, t / 10), r, np.full(2, t + 1), t == terminated_at, t == truncated_at
        )


def test_truncation_is_not_terminal() -> None:
    buf = ReplayBuffer(2, 1, 10, seed=0)
    _fill(buf, [1.0, 2.0], terminated_at=None, truncated_at=1)
    _fill(buf, [3.0], terminated_at=0, truncated_at=None)
    np.testing.assert_array_equal(buf.terminated[:3], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(buf.discounts[:3], [0.99, 0.99, 0.99], rtol=1e-7)


def test_n_step_returns_by_hand() -> None:
    g = 0.5
    buf = ReplayBuffer(2, 1, 10, seed=0, n_step=3, gamma=g)
    _fill(buf, [1.0, 2.0, 4.0, 8.0], terminated_at=3, truncated_at=None)
    assert buf.size == 4
    # R_0 = 1 + .5·2 + .25·4, next obs = s_3, bootstrap γ³; the tail ends terminal at s_4
    np.testing.assert_allclose(buf.rewards[:4], [3.0, 2 + 2 + 2, 4 + 4, 8], rtol=1e-6)
    np.testing.assert_allclose(buf.discounts[:4], [g**3, g**3, g**2, g], rtol=1e-6)
    np.testing.assert_array_equal(buf.next_obs[:4, 0], [3, 4, 4, 4])
    np.testing.assert_array_equal(buf.terminated[:4], [0, 1, 1, 1])
    np.testing.assert_array_equal(buf.obs[:4, 0], [0, 1, 2, 3])


def test_n_step_truncation_bootstraps_from_last_state() -> None:
    buf = ReplayBuffer(2, 1, 10, seed=0, n_step=5, gamma=0.9)
    _fill(buf, [1.0, 1.0], terminated_at=None, truncated_at=1)
    np.testing.assert_array_equal(buf.terminated[:2], [0, 0])
    np.testing.assert_allclose(buf.rewards[:2], [1.9, 1.0], rtol=1e-6)
    np.testing.assert_allclose(buf.discounts[:2], [0.81, 0.9], rtol=1e-6)


def test_ring_buffer_wraps_and_samples_with_own_generator() -> None:
    a, b = ReplayBuffer(2, 1, 4, seed=7), ReplayBuffer(2, 1, 4, seed=7)
    for buf in (a, b):
        _fill(buf, [float(i) for i in range(6)], None, None)
    assert a.size == 4 and a.pos == 2
    np.testing.assert_array_equal(a.rewards, [4, 5, 2, 3])
    np.random.seed(123)  # the global RNG must not matter
    s1 = a.sample(16)
    np.random.seed(999)
    s2 = b.sample(16)
    assert s1.indices.tolist() == s2.indices.tolist()
    assert set(s1.indices.tolist()) <= {0, 1, 2, 3}


def test_state_dict_round_trip_continues_identically() -> None:
    a = PrioritizedReplayBuffer(2, 1, 8, seed=1, n_step=2)
    _fill(a, [1.0, 2.0, 3.0], None, None)  # leaves one pending n-step entry
    b = PrioritizedReplayBuffer(2, 1, 8, seed=99, n_step=2)
    b.load_state_dict(a.state_dict())
    for buf in (a, b):
        _fill(buf, [5.0, 6.0], 1, None)
    assert a.sample(8).indices.tolist() == b.sample(8).indices.tolist()
    np.testing.assert_array_equal(a.rewards, b.rewards)
    np.testing.assert_array_equal(a.tree, b.tree)


def test_prioritized_sampling_follows_priorities() -> None:
    import torch

    buf = PrioritizedReplayBuffer(1, 1, 4, seed=0, alpha=1.0, eps=1e-9)
    for _ in range(4):
        buf.add(np.zeros(1), np.zeros(1), 0.0, np.zeros(1), False, False)
    buf.update_priorities(torch.arange(4), torch.tensor([1.0, 1.0, 2.0, 4.0]))
    assert buf.tree[1] == pytest.approx(8.0)
    counts = np.zeros(4)
    for _ in range(500):
        counts += np.bincount(buf.sample(8).indices.numpy(), minlength=4)
    np.testing.assert_allclose(counts / counts.sum(), [1 / 8, 1 / 8, 2 / 8, 4 / 8], atol=0.02)
    batch = buf.sample(8)
    buf.beta = 1.0
    batch = buf.sample(8)
    # w_i ∝ (N·P(i))^-β, normalised by the max: P = 1/8 → 1, P = 1/2 → 1/4
    w = {int(i): float(x) for i, x in zip(batch.indices, batch.weights, strict=True)}
    for i, x in w.items():
        assert x == pytest.approx(
            {0: 1.0, 1: 1.0, 2: 0.5, 3: 0.25}[i] / max({0: 1.0, 1: 1.0, 2: 0.5, 3: 0.25}[j] for j in w),
            rel=1e-5,
        )


def test_memory_of_one_million_prsa_transitions_is_as_documented() -> None:
    buf = ReplayBuffer(44, 2, 1000, seed=0)
    assert buf.nbytes / 1000 == 372  # docs/agents.md: 1M transitions take 372 MB


def test_add_random_transitions_fills_rows_in_range_and_repeats_by_seed() -> None:
    a = add_random_transitions(ReplayBuffer(4, 2, 50, seed=0), 30, seed=7)
    b = add_random_transitions(ReplayBuffer(4, 2, 50, seed=0), 30, seed=7)
    c = add_random_transitions(ReplayBuffer(4, 2, 50, seed=0), 30, seed=8)
    assert a.size == 30
    rows = slice(0, 30)
    assert np.all((a.obs[rows] >= 0) & (a.obs[rows] < 1)) and np.all(np.abs(a.actions[rows]) <= 1)
    assert not a.terminated[rows].any()
    assert np.array_equal(a.obs[rows], b.obs[rows]) and np.array_equal(a.next_obs[rows], b.next_obs[rows])
    assert not np.array_equal(a.obs[rows], c.obs[rows])
