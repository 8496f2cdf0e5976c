"""Replay buffers: uniform (SAC, IRSAC, TD3), proportional prioritized (TD3 option), both
with optional n-step returns, and uniform with a stored intrinsic reward (IRSAC with
``intrinsic_at="collection"``).

* Preallocated numpy arrays; ``add`` copies one transition in, ``sample`` gathers a batch.
* ``terminated`` is stored apart from truncation: a time-limit truncation is *not*
  terminal, so the critic target bootstraps from ``next_obs`` there.
* With n-step returns each stored transition carries its own ``discount`` = γ^k, where
  k ≤ n is the number of rewards summed (shorter at the end of an episode).
* Sampling draws from the buffer's own seeded ``np.random.Generator``.
* ``state_dict`` holds only numpy arrays, ints and floats (the checkpoint turns the
  arrays into tensors), so a checkpoint can be loaded with ``weights_only=True``.

Memory: every field is float32, so one transition of the 44-value PRSA state with a
2-value action takes (44 + 44 + 2 + 1 + 1 + 1) · 4 = 372 bytes; 1M transitions take
372 MB (plus 16.8 MB of float64 sum tree with ``prioritized``, 4 MB of r_in with
``IntrinsicReplayBuffer``).
"""

from __future__ import annotations

from collections import deque
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

FloatArray = NDArray[np.float32]


class ReplayBatch(NamedTuple):
    """One sampled mini-batch, as float32 torch tensors (``indices`` int64)."""

    obs: Tensor  # (B, obs_dim)
    actions: Tensor  # (B, act_dim), in [-1, 1]
    rewards: Tensor  # (B,) extrinsic reward (n-step: discounted sum of k rewards)
    next_obs: Tensor  # (B, obs_dim) the state k steps later
    terminated: Tensor  # (B,) 1.0 where next_obs is terminal (no bootstrap), 0.0 else
    discounts: Tensor  # (B,) γ^k applied to the bootstrap value
    weights: Tensor  # (B,) importance-sampling weights (all ones for uniform replay)
    indices: Tensor  # (B,) buffer rows, for priority updates
    intrinsic_rewards: Tensor | None = None  # (B,) r_in stored at collection (IntrinsicReplayBuffer)


def random_batch(batch_size: int, obs_dim: int, act_dim: int, seed: int = 0) -> ReplayBatch:
    """A mini-batch of random transitions (uniform weights, no terminals, γ = 0.99): what
    benchmarks and tests of an update need when the data's values do not matter."""
    g = torch.Generator().manual_seed(seed)
    return ReplayBatch(
        obs=torch.randn(batch_size, obs_dim, generator=g),
        actions=torch.rand(batch_size, act_dim, generator=g) * 2 - 1,
        rewards=torch.randn(batch_size, generator=g),
        next_obs=torch.randn(batch_size, obs_dim, generator=g),
        terminated=torch.zeros(batch_size),
        discounts=torch.full((batch_size,), 0.99),
        weights=torch.ones(batch_size),
        indices=torch.arange(batch_size),
    )


def add_random_transitions(buffer: ReplayBuffer, n: int, seed: int = 0) -> ReplayBuffer:
    """Add ``n`` random transitions (observations in [0, 1), actions in [-1, 1], rewards in
    [0, 1), no terminals) and return the buffer: the replay that benchmarks of an update
    learn from when the data's values do not matter (the update's arithmetic does not)."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        obs = rng.random(buffer.obs_dim).astype(np.float32)
        action = rng.uniform(-1, 1, buffer.act_dim).astype(np.float32)
        reward = float(rng.random())
        buffer.add(obs, action, reward, rng.random(buffer.obs_dim).astype(np.float32), False, False)
    return buffer


class _Pending(NamedTuple):
    obs: FloatArray
    action: FloatArray
    reward: float


class ReplayBuffer:
    """Uniform replay over a ring buffer of ``capacity`` transitions."""

    def __init__(
        self, obs_dim: int, act_dim: int, capacity: int, seed: int, n_step: int = 1, gamma: float = 0.99
    ) -> None:
        if capacity <= 0 or n_step <= 0:
            raise ValueError("capacity and n_step must be positive")
        self.capacity, self.obs_dim, self.act_dim = capacity, obs_dim, act_dim
        self.n_step, self.gamma = n_step, gamma
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, act_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.discounts = np.zeros(capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)
        self._pending: deque[_Pending] = deque()  # n-step window of the running episode

    def __len__(self) -> int:
        return self.size

    @property
    def nbytes(self) -> int:
        """Bytes held by the preallocated arrays (the whole capacity)."""
        arrays = (self.obs, self.next_obs, self.actions, self.rewards, self.terminated, self.discounts)
        return sum(a.nbytes for a in arrays)

    # ---- writing -----------------------------------------------------------------------

    def add(
        self,
        obs: NDArray[Any],
        action: NDArray[Any],
        reward: float,
        next_obs: NDArray[Any],
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Store one env step. ``truncated`` ends the episode without making it terminal."""
        if self.n_step == 1:
            self._write(obs, action, reward, next_obs, terminated, self.gamma)
            return
        self._pending.append(_Pending(np.array(obs, np.float32), np.array(action, np.float32), float(reward)))
        if len(self._pending) == self.n_step:
            self._emit_oldest(next_obs, terminated)
        if terminated or truncated:  # flush the shorter tails of the episode
            while self._pending:
                self._emit_oldest(next_obs, terminated)

    def _emit_oldest(self, next_obs: NDArray[Any], terminated: bool) -> None:
        ret, discount = 0.0, 1.0
        for item in self._pending:
            ret += discount * item.reward
            discount *= self.gamma
        first = self._pending.popleft()
        self._write(first.obs, first.action, ret, next_obs, terminated, discount)

    def _write(
        self,
        obs: NDArray[Any],
        action: NDArray[Any],
        reward: float,
        next_obs: NDArray[Any],
        terminated: bool,
        discount: float,
    ) -> None:
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = float(terminated)
        self.discounts[i] = discount
        self._on_write(i)
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def _on_write(self, index: int) -> None:
        """Hook for the subclasses (priorities, unscored rows)."""

    # ---- reading -----------------------------------------------------------------------

    def sample(self, batch_size: int) -> ReplayBatch:
        """A uniform batch, drawn with replacement from the stored transitions."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        return self._gather(idx, np.ones(batch_size, dtype=np.float32))

    def _gather(self, idx: NDArray[np.int64], weights: FloatArray) -> ReplayBatch:
        return ReplayBatch(
            obs=torch.from_numpy(self.obs[idx]),
            actions=torch.from_numpy(self.actions[idx]),
            rewards=torch.from_numpy(self.rewards[idx]),
            next_obs=torch.from_numpy(self.next_obs[idx]),
            terminated=torch.from_numpy(self.terminated[idx]),
            discounts=torch.from_numpy(self.discounts[idx]),
            weights=torch.from_numpy(weights),
            indices=torch.from_numpy(idx.astype(np.int64)),
        )

    def update_priorities(self, indices: Tensor, td_errors: Tensor) -> None:
        """No-op for uniform replay."""

    # ---- checkpointing -----------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Plain arrays and numbers only (the filled rows, not the whole capacity)."""
        n = self.size
        pending = list(self._pending)
        return {
            "capacity": self.capacity,
            "pos": self.pos,
            "size": self.size,
            "obs": self.obs[:n].copy(),
            "next_obs": self.next_obs[:n].copy(),
            "actions": self.actions[:n].copy(),
            "rewards": self.rewards[:n].copy(),
            "terminated": self.terminated[:n].copy(),
            "discounts": self.discounts[:n].copy(),
            "rng": rng_state(self.rng),
            "pending_obs": np.array([p.obs for p in pending], np.float32).reshape(-1, self.obs_dim),
            "pending_actions": np.array([p.action for p in pending], np.float32).reshape(-1, self.act_dim),
            "pending_rewards": np.array([p.reward for p in pending], np.float64),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"buffer capacity {state['capacity']} != configured {self.capacity}")
        n = int(state["size"])
        self.pos, self.size = int(state["pos"]), n
        for name in ("obs", "next_obs", "actions", "rewards", "terminated", "discounts"):
            getattr(self, name)[:n] = np.asarray(state[name])
        set_rng_state(self.rng, state["rng"])
        self._pending = deque(
            _Pending(np.asarray(o, np.float32), np.asarray(a, np.float32), float(r))
            for o, a, r in zip(
                state["pending_obs"], state["pending_actions"], state["pending_rewards"], strict=True
            )
        )


class IntrinsicReplayBuffer(ReplayBuffer):
    """Uniform one-step replay whose rows also hold an intrinsic reward r_in, written once per
    row by the agent (IRSAC with ``intrinsic_at="collection"``) and sampled beside r_ex.

    A row is *unscored* from its write until the agent's next :meth:`store_intrinsic`; the
    agent scores the unscored rows (the newest ones, ending at ``pos``) before it samples, and
    :meth:`sample` refuses while any are left, so no batch carries a row without its r_in.
    """

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, seed: int, gamma: float = 0.99) -> None:
        super().__init__(obs_dim, act_dim, capacity, seed, 1, gamma)
        self.intrinsic_rewards = np.zeros(capacity, dtype=np.float32)
        self.unscored = 0  # rows written since the last store_intrinsic (at most capacity)

    @property
    def nbytes(self) -> int:
        return super().nbytes + self.intrinsic_rewards.nbytes

    def _on_write(self, index: int) -> None:
        self.unscored = min(self.unscored + 1, self.capacity)

    def unscored_rows(self) -> NDArray[np.int64]:
        """Buffer rows written since the last :meth:`store_intrinsic`, oldest first."""
        return (self.pos - self.unscored + np.arange(self.unscored, dtype=np.int64)) % self.capacity

    def store_intrinsic(self, rows: NDArray[np.int64], r_in: FloatArray) -> None:
        """Write the r_in of :meth:`unscored_rows` (all of them, in that order)."""
        if not np.array_equal(rows, self.unscored_rows()):
            raise ValueError("store_intrinsic must score exactly the rows of unscored_rows()")
        self.intrinsic_rewards[rows] = r_in
        self.unscored = 0

    def sample(self, batch_size: int) -> ReplayBatch:
        if self.unscored:
            raise ValueError(f"{self.unscored} stored transition(s) have no r_in yet: store_intrinsic first")
        return super().sample(batch_size)

    def _gather(self, idx: NDArray[np.int64], weights: FloatArray) -> ReplayBatch:
        batch = super()._gather(idx, weights)
        return batch._replace(intrinsic_rewards=torch.from_numpy(self.intrinsic_rewards[idx]))

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state.update(intrinsic_rewards=self.intrinsic_rewards[: self.size].copy(), unscored=self.unscored)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.intrinsic_rewards[: self.size] = np.asarray(state["intrinsic_rewards"])
        self.unscored = int(state["unscored"])


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional prioritized replay (Schaul et al. 2016) on an array sum tree.

    P(i) = p_i^α / Σ p^α; new transitions get the running max priority; IS weights
    w_i = (N·P(i))^-β / max_j w_j, with β annealed linearly to 1 by the caller.
    Sampling is stratified: one uniform draw in each of B equal slices of the total mass.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        capacity: int,
        seed: int,
        n_step: int = 1,
        gamma: float = 0.99,
        alpha: float = 0.6,
        eps: float = 1e-6,
    ) -> None:
        super().__init__(obs_dim, act_dim, capacity, seed, n_step, gamma)
        self.alpha, self.eps = alpha, eps
        self.leaves = 1 << max(0, (capacity - 1).bit_length())
        self.tree = np.zeros(2 * self.leaves, dtype=np.float64)  # tree[1] = total mass
        self.max_priority = 1.0
        self.beta = 0.4

    def _set(self, idx: NDArray[np.int64], values: NDArray[np.float64]) -> None:
        node = idx + self.leaves
        self.tree[node] = values
        node //= 2
        while node[0] >= 1:  # all leaves share the same depth: walk the levels together
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]
            node //= 2

    def _on_write(self, index: int) -> None:
        self._set(np.array([index], np.int64), np.array([self.max_priority**self.alpha]))

    def sample(self, batch_size: int) -> ReplayBatch:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        total = self.tree[1]
        bounds = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        node = np.ones(batch_size, dtype=np.int64)
        while node[0] < self.leaves:
            left = 2 * node
            go_right = bounds > self.tree[left]
            bounds = np.where(go_right, bounds - self.tree[left], bounds)
            node = np.where(go_right, left + 1, left)
        idx = np.minimum(node - self.leaves, self.size - 1)  # float round-off guard
        probs = self.tree[idx + self.leaves] / total
        weights = (self.size * probs) ** (-self.beta)
        weights = (weights / weights.max()).astype(np.float32)
        return self._gather(idx, weights)

    def update_priorities(self, indices: Tensor, td_errors: Tensor) -> None:
        prio = np.abs(td_errors.detach().double().numpy()) + self.eps
        self.max_priority = max(self.max_priority, float(prio.max()))
        self._set(indices.numpy().astype(np.int64), prio**self.alpha)

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state.update(tree=self.tree.copy(), max_priority=self.max_priority, beta=self.beta)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.tree[:] = np.asarray(state["tree"])
        self.max_priority, self.beta = float(state["max_priority"]), float(state["beta"])


# ---- numpy Generator state as plain ints (no pickled objects in checkpoints) ------------


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """``bit_generator.state`` of a generator: a dict of str and (big) ints."""
    state: dict[str, Any] = dict(rng.bit_generator.state)
    return state


def set_rng_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    if state.get("bit_generator") != type(rng.bit_generator).__name__:
        raise ValueError(
            f"rng state is for {state.get('bit_generator')}, not {type(rng.bit_generator).__name__}"
        )
    rng.bit_generator.state = state
