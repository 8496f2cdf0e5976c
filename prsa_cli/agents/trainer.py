"""The generic off-policy training loop: any gymnasium env with Box observations and Box
actions, any agent config (SAC, IRSAC, TD3), exact checkpoint/resume.

Per env step (``train_every`` = 2, ``gradient_steps`` = 1 by default: one update every
second env step, see ``docs/learning.md``):

    act (uniform random before ``learning_starts``) → env.step → buffer.add
    → gradient update(s) → episode end: callbacks (the runner evaluates there), maybe checkpoint

Exact resume. Periodic checkpoints are taken only at episode boundaries, after an
episode ends and before the env is reset. At that point the whole state of the run is
the agent, the buffer, the counters and the RNG states (Python, numpy, torch, the
agent's generators and the env's ``np_random``; :mod:`prsa_cli.agents.resume`), all of
which the checkpoint holds, so a run split N + N equals an uninterrupted 2N run bit for bit
(same machine, same ``threads``). A checkpoint written mid-episode (a graceful stop, or
the last step of a run that ends mid-episode) is marked ``exact=False``: resuming it
abandons the running episode (its transitions stay in the buffer, not terminal) and starts
a new one.

Agents act on [-1, 1]^A; the trainer maps actions affinely to the env's bounds.
"""

from __future__ import annotations

import hashlib
import json
import random
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from prsa_cli.agents import checkpoint as ckpt
from prsa_cli.agents import resume
from prsa_cli.agents.base import Agent, flush_denormals
from prsa_cli.agents.buffer import ReplayBuffer
from prsa_cli.agents.config import AnyAgentConfig, stored_config
from prsa_cli.agents.factory import build_agent
from prsa_cli.errors import CheckpointError, InputError, TrainingError

EnvSource = gym.Env[Any, Any] | Callable[[], gym.Env[Any, Any]]


# ---- records handed to callbacks -----------------------------------------------------------


@dataclass(frozen=True)
class EpisodeStats:
    """One finished training episode. ``info`` is the env's info dict of its last step
    (for the navigation env: outcome, risk_index, reward_components, ...)."""

    index: int
    global_step: int
    episode_return: float
    length: int
    terminated: bool
    truncated: bool
    info: Mapping[str, Any]


@dataclass
class TrainResult:
    status: Literal["completed", "interrupted"]
    global_step: int
    n_updates: int
    n_episodes: int
    episode_returns: list[float]
    last_checkpoint: Path | None
    steps_per_s: float


class Callback:
    """Hooks of the training loop; override what you need. All default to no-ops."""

    def on_episode_end(self, episode: EpisodeStats) -> None:
        """After each training episode."""

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        """Every ``log_every`` updates: means of the losses, α, r_in, ... and ``charts/SPS``."""

    def before_checkpoint(self, global_step: int) -> None:
        """Before a checkpoint file is written. A resume starts from the newest checkpoint and
        does not log the steps before it again, so what was logged up to here must be durable
        by the time the file exists."""

    def on_checkpoint(self, global_step: int, path: Path) -> None:
        """After a checkpoint file is written."""


# ---- helpers -----------------------------------------------------------------------------


def spec_hash_of(config: AnyAgentConfig, obs_space: gym.spaces.Box, act_space: gym.spaces.Box) -> str:
    """Default spec hash: the agent config and the env's spaces (16 hex digits)."""
    doc = {
        "agent": config.model_dump(mode="json"),
        "obs": [list(obs_space.shape), obs_space.low.tolist(), obs_space.high.tolist()],
        "act": [list(act_space.shape), act_space.low.tolist(), act_space.high.tolist()],
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def _check_spaces(env: gym.Env[Any, Any]) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    obs_space, act_space = env.observation_space, env.action_space
    name = getattr(env.spec, "id", None) or type(env.unwrapped).__name__
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise InputError(
            f"env {name}: observation_space is {obs_space}; the agents need a 1-D Box. "
            "Fix: flatten the observation (gymnasium.wrappers.FlattenObservation)."
        )
    if not isinstance(act_space, gym.spaces.Box) or len(act_space.shape) != 1:
        raise InputError(
            f"env {name}: action_space is {act_space}; the agents need a 1-D Box (continuous control)."
        )
    if not (np.all(np.isfinite(act_space.low)) and np.all(np.isfinite(act_space.high))):
        raise InputError(
            f"env {name}: action_space {act_space} has infinite bounds; the agents need finite ones."
        )
    return obs_space, act_space


def _seeds(seed: int, n: int) -> list[int]:
    """n independent 32-bit seeds derived from the run seed."""
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(n)]


class ActionScaler:
    """[-1, 1]^A ↔ the env's Box bounds (identity, bit-exact, for [-1, 1] bounds)."""

    def __init__(self, space: gym.spaces.Box) -> None:
        self.low = space.low.astype(np.float64)
        self.high = space.high.astype(np.float64)
        self.identity = bool(np.all(self.low == -1.0) and np.all(self.high == 1.0))
        self.dtype = space.dtype

    def to_env(self, action: NDArray[Any]) -> NDArray[Any]:
        if self.identity:
            return np.asarray(action, dtype=self.dtype)
        return (self.low + (np.asarray(action, np.float64) + 1.0) * 0.5 * (self.high - self.low)).astype(
            self.dtype
        )


class AgentPolicy:
    """A trained agent as a ``NavigationPolicy``: the deterministic mean action, env-scaled."""

    def __init__(self, agent: Agent, action_space: gym.spaces.Box) -> None:
        self.agent = agent
        self.scaler = ActionScaler(action_space)

    def reset(self, env: Any = None) -> None:
        """Learned agents are memoryless."""

    def act(self, obs: NDArray[Any], env: Any = None) -> NDArray[Any]:
        return self.scaler.to_env(self.agent.act(obs, deterministic=True))


def load_policy(path: str | Path, env: gym.Env[Any, Any]) -> AgentPolicy:
    """The evaluation policy of a checkpoint (checks that its spaces fit ``env``)."""
    payload = ckpt.load_checkpoint(path)
    config = stored_config(payload["agent_config"])
    obs_space, act_space = _check_spaces(env)
    dims = (int(obs_space.shape[0]), int(act_space.shape[0]))
    if tuple(payload["dims"]) != dims:
        raise CheckpointError(
            f"{path}: checkpoint is for (obs, act) dims {tuple(payload['dims'])}, env has {dims}."
        )
    agent = build_agent(config, *dims, seed=0)
    state = payload["agent"]
    if set(state) == {"actor"}:  # an actor-only policy file (ckpt.policy_only)
        agent.modules["actor"].load_state_dict(state["actor"])
    else:
        agent.load_state_dict(state)
    return AgentPolicy(agent, act_space)


# ---- the trainer ----------------------------------------------------------------------------


@dataclass
class _Episode:
    ret: float = 0.0
    length: int = 0


@dataclass
class _MetricWindow:
    values: dict[str, list[Tensor]] = field(default_factory=dict)
    n_updates: int = 0
    t0: float = field(default_factory=time.perf_counter)
    step0: int = 0


class Trainer:
    """Train one agent on one env.

    Args:
        env: an env, or a zero-argument factory of one (Box obs, Box actions).
        config: SACConfig | IRSACConfig | TD3Config.
        seed: run seed; every RNG of the run is derived from it.
        total_steps: env steps of the whole run.
        checkpoint_dir: where ``ckpt_*.pt`` go (None: no checkpoints).
        checkpoint_every: env steps between checkpoints (taken at the next episode end).
        keep_last_k: how many checkpoints to keep.
        callbacks: :class:`Callback` hooks (episode end, metrics, checkpoint).
        spec_hash: the experiment spec's hash, stored in and checked against checkpoints
            (default: a hash of the agent config and the env's spaces).
        stop_event: set it (e.g. from a SIGINT/SIGTERM handler) to stop gracefully: the
            trainer writes a checkpoint and returns status "interrupted".
    """

    def __init__(
        self,
        env: EnvSource,
        config: AnyAgentConfig,
        *,
        seed: int,
        total_steps: int,
        checkpoint_dir: str | Path | None = None,
        checkpoint_every: int | None = None,
        keep_last_k: int = 3,
        callbacks: Sequence[Callback] = (),
        spec_hash: str | None = None,
        stop_event: threading.Event | None = None,
    ) -> None:
        if total_steps < 0:
            raise InputError(f"total_steps must be >= 0, got {total_steps}")
        if checkpoint_every is not None and checkpoint_every <= 0:
            raise InputError(f"checkpoint_every must be positive, got {checkpoint_every}")
        self.env = env() if callable(env) and not isinstance(env, gym.Env) else env
        obs_space, act_space = _check_spaces(self.env)
        self.obs_dim, self.act_dim = int(obs_space.shape[0]), int(act_space.shape[0])
        self.config = config
        self.seed, self.total_steps = seed, total_steps
        self.checkpoint_dir = None if checkpoint_dir is None else Path(checkpoint_dir)
        self.checkpoint_every, self.keep_last_k = checkpoint_every, keep_last_k
        self.callbacks = list(callbacks)
        self.spec_hash = spec_hash or spec_hash_of(config, obs_space, act_space)
        self.stop_event = stop_event or threading.Event()
        self.scaler = ActionScaler(act_space)

        torch.set_num_threads(config.threads)
        s_torch, s_agent, s_buffer, s_trainer, s_env, s_python = _seeds(seed, 6)
        random.seed(s_python)  # nothing here draws from it; seeded and saved for user code
        torch.manual_seed(s_torch)
        self.agent = build_agent(config, self.obs_dim, self.act_dim, s_agent)
        self.buffer: ReplayBuffer = self.agent.make_buffer(config.buffer_size, s_buffer)
        self.rng = np.random.default_rng(s_trainer)  # warm-up actions
        self.env_seed = s_env

        self.global_step = 0
        self.n_updates = 0
        self.n_episodes = 0
        self.n_resets = 0
        self.episode_log: list[tuple[int, float, int]] = []  # (global_step, return, length)
        self.last_checkpoint: Path | None = None
        self._next_checkpoint = checkpoint_every or 0
        self._obs: NDArray[np.float32] | None = None  # None: the next step starts an episode
        self._episode = _Episode()
        self._window = _MetricWindow()

    # ---- public API -------------------------------------------------------------------

    @property
    def episode_returns(self) -> list[float]:
        return [r for _, r, _ in self.episode_log]

    def request_stop(self) -> None:
        """Ask the loop to stop after the current step (safe from a signal handler)."""
        self.stop_event.set()

    def run(self, until: int | None = None) -> TrainResult:
        """Train up to ``until`` (default ``total_steps``) env steps; returns the outcome.

        Raises :class:`TrainingError` on a non-finite loss (no checkpoint is written
        after it, so the last good one stays the newest).
        """
        end = self.total_steps if until is None else min(until, self.total_steps)
        t0, step0 = time.perf_counter(), self.global_step
        self._window.t0, self._window.step0 = t0, self.global_step
        status: Literal["completed", "interrupted"] = "completed"
        with flush_denormals():  # the updates' speed; their results are unchanged (see there)
            while self.global_step < end:
                if self.stop_event.is_set():
                    status = "interrupted"
                    break
                self._env_step()
        if self.checkpoint_dir is not None and (
            status == "interrupted" or self.global_step >= self.total_steps
        ):
            self.save_checkpoint()
        elapsed = max(time.perf_counter() - t0, 1e-9)
        return TrainResult(
            status=status,
            global_step=self.global_step,
            n_updates=self.n_updates,
            n_episodes=self.n_episodes,
            episode_returns=self.episode_returns,
            last_checkpoint=self.last_checkpoint,
            steps_per_s=(self.global_step - step0) / elapsed,
        )

    # ---- the loop ---------------------------------------------------------------------

    def _env_step(self) -> None:
        c = self.config
        if self._obs is None:
            obs, _ = self.env.reset(seed=self.env_seed if self.n_resets == 0 else None)
            self.n_resets += 1
            self._obs = np.asarray(obs, dtype=np.float32)
            self._episode = _Episode()
        obs = self._obs
        if self.global_step < c.learning_starts:
            action = self.rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        else:
            action = self.agent.act(obs)
        next_obs, reward, terminated, truncated, info = self.env.step(self.scaler.to_env(action))
        next_obs = np.asarray(next_obs, dtype=np.float32)
        self.buffer.add(obs, action, float(reward), next_obs, bool(terminated), bool(truncated))
        self.global_step += 1
        self._episode.ret += float(reward)
        self._episode.length += 1

        if self.global_step >= c.learning_starts and self.global_step % c.train_every == 0:
            for _ in range(c.gradient_steps):
                self._update()

        if terminated or truncated:
            self._end_episode(bool(terminated), bool(truncated), info)
        else:
            self._obs = next_obs

    def _update(self) -> None:
        c = self.config
        try:
            metrics = self.agent.learn(self.buffer, self.n_updates)
        except TrainingError as exc:
            last = f" The last good checkpoint is {self.last_checkpoint}." if self.last_checkpoint else ""
            raise TrainingError(f"{exc.message} (env step {self.global_step}).{last}") from None
        self.n_updates += 1
        window = self._window
        for key, value in metrics.items():
            window.values.setdefault(key, []).append(value)
        window.n_updates += 1
        if window.n_updates >= c.log_every:
            self._flush_metrics()

    def _flush_metrics(self) -> None:
        window = self._window
        now = time.perf_counter()
        out = {k: float(torch.stack(v).mean()) for k, v in window.values.items()}
        out["charts/SPS"] = (self.global_step - window.step0) / max(now - window.t0, 1e-9)
        out["charts/n_updates"] = float(self.n_updates)
        self._window = _MetricWindow(t0=now, step0=self.global_step)
        for cb in self.callbacks:
            cb.on_metrics(self.global_step, out)

    def _end_episode(self, terminated: bool, truncated: bool, info: Mapping[str, Any]) -> None:
        ep = self._episode
        self.n_episodes += 1
        self.episode_log.append((self.global_step, ep.ret, ep.length))
        stats = EpisodeStats(
            self.n_episodes, self.global_step, ep.ret, ep.length, terminated, truncated, info
        )
        for cb in self.callbacks:
            cb.on_episode_end(stats)
        self._obs = None
        if (
            self.checkpoint_dir is not None
            and self.checkpoint_every is not None
            and self.global_step >= self._next_checkpoint
            and self.global_step < self.total_steps
        ):
            self.save_checkpoint()

    # ---- checkpoints ------------------------------------------------------------------

    def checkpoint_payload(self, resumable: bool = True) -> dict[str, Any]:
        """The run as a checkpoint payload (layout: :mod:`prsa_cli.agents.checkpoint`).

        ``resumable``: everything needed to continue this run exactly (see the module
        docstring); otherwise the policy file's part only (no replay buffer, no RNG states).
        """
        policy = {
            "spec_hash": self.spec_hash,
            "kind": self.config.kind,
            "agent_config": self.config.model_dump(mode="json"),
            "dims": [self.obs_dim, self.act_dim],
            "seed": self.seed,
            "threads": self.config.threads,
            "counters": {
                "global_step": self.global_step,
                "n_updates": self.n_updates,
                "n_episodes": self.n_episodes,
                "n_resets": self.n_resets,
                "next_checkpoint": self._next_checkpoint,
            },
            "agent": self.agent.state_dict(),
        }
        if not resumable:
            return policy
        window = self._window
        return {
            **policy,
            "buffer": self.buffer.state_dict(),
            "rng": resume.rng_states(self.rng, self.env),
            "trainer": {
                "exact": self._obs is None,
                "episode_log": [list(e) for e in self.episode_log],
                "episode_return": self._episode.ret,
                "episode_length": self._episode.length,
                "metric_window": {k: torch.stack(v) for k, v in window.values.items()},
                "metric_window_updates": window.n_updates,
            },
        }

    def save_checkpoint(self) -> Path:
        """Write a checkpoint now (exact iff at an episode boundary)."""
        if self.checkpoint_dir is None:
            raise InputError("save_checkpoint() needs a checkpoint_dir")
        for cb in self.callbacks:
            cb.before_checkpoint(self.global_step)
        path = ckpt.save_checkpoint(
            self.checkpoint_dir, self.global_step, self.checkpoint_payload(), self.keep_last_k
        )
        self.last_checkpoint = path
        if self.checkpoint_every:
            while self._next_checkpoint <= self.global_step:
                self._next_checkpoint += self.checkpoint_every
        for cb in self.callbacks:
            cb.on_checkpoint(self.global_step, path)
        return path

    def load_checkpoint(self, path: str | Path, *, force: bool = False) -> bool:
        """Restore the run from a checkpoint file (or the newest one in a folder).

        Returns whether the resume is exact (the checkpoint was at an episode boundary).
        Refuses another format version or spec hash unless ``force``.
        """
        p = Path(path)
        if p.is_dir():
            found = ckpt.latest_checkpoint(p)
            if found is None:
                raise CheckpointError(f"{p}: no ckpt_*.pt checkpoint in this folder.")
            p = found
        payload = ckpt.load_checkpoint(p, spec_hash=self.spec_hash, force=force)
        try:
            self._restore(payload)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise CheckpointError(
                f"{p}: the checkpoint does not fit this run ({type(exc).__name__}: {exc}). "
                "Fix: resume with the spec that wrote it."
            ) from None
        self.last_checkpoint = p
        return bool(payload["trainer"]["exact"])

    def _restore(self, payload: dict[str, Any]) -> None:
        if tuple(payload["dims"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"(obs, act) dims {tuple(payload['dims'])} != {(self.obs_dim, self.act_dim)}")
        self.agent.load_state_dict(payload["agent"])
        resume.restore_buffer(self.buffer, payload["buffer"])
        c = payload["counters"]
        self.global_step, self.n_updates = int(c["global_step"]), int(c["n_updates"])
        self.n_episodes, self.n_resets = int(c["n_episodes"]), int(c["n_resets"])
        self._next_checkpoint = int(c["next_checkpoint"])
        resume.restore_rng_states(payload["rng"], self.rng, self.env)
        t = payload["trainer"]
        self.episode_log = [(int(s), float(ret), int(n)) for s, ret, n in t["episode_log"]]
        self._obs = None  # exact: at a boundary anyway; inexact: abandon the running episode
        self._episode = _Episode()
        self._window = _MetricWindow(
            values={k: list(v.unbind(0)) for k, v in t["metric_window"].items()},
            n_updates=int(t["metric_window_updates"]),
        )
