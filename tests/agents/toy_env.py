"""A tiny deterministic-length continuous-control env for fast trainer tests.

Episodes last exactly ``horizon`` steps; odd episodes end *terminated*, even ones
*truncated* (time limit), so a run of k·horizon steps always stops at an episode
boundary. The reset state is drawn from ``np_random``. ``nan_after`` makes the reward
NaN from that global step on (NaN-guard test).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ToyEnv(gym.Env[np.ndarray, np.ndarray]):
    def __init__(self, horizon: int = 10, obs_dim: int = 6, nan_after: int | None = None) -> None:
        self.observation_space = spaces.Box(-10.0, 10.0, (obs_dim,), np.float32)
        self.action_space = spaces.Box(np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32))
        self.horizon, self.nan_after = horizon, nan_after
        self.episodes = 0
        self.total_steps = 0
        self.state = np.zeros(obs_dim, np.float32)
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(0.1, 2.0, self.observation_space.shape).astype(np.float32)
        self.t = 0
        self.episodes += 1
        return self.state.copy(), {}

    def get_checkpoint_state(self) -> dict[str, Any]:
        """What the next episode depends on besides the agent: RNG and counters."""
        return {
            "rng": self.np_random.bit_generator.state,
            "episodes": self.episodes,
            "total": self.total_steps,
        }

    def set_checkpoint_state(self, state: dict[str, Any]) -> None:
        gen = np.random.Generator(np.random.PCG64())
        gen.bit_generator.state = state["rng"]
        self.np_random = gen
        self.episodes, self.total_steps = int(state["episodes"]), int(state["total"])

    def step(self, action: np.ndarray):
        self.t += 1
        self.total_steps += 1
        a = np.asarray(action, np.float64)
        self.state = np.clip(0.9 * self.state + 0.1 * np.resize(a, self.state.shape), -10, 10).astype(
            np.float32
        )
        reward = float(-np.sum(self.state**2) - 0.1 * np.sum(a**2))
        if self.nan_after is not None and self.total_steps > self.nan_after:
            reward = float("nan")
        done = self.t >= self.horizon
        terminated = done and self.episodes % 2 == 1
        truncated = done and not terminated
        return self.state.copy(), reward, terminated, truncated, {"outcome": "running", "t": self.t}
