"""What a resumable checkpoint holds besides the agent, and how it is put back: the replay
buffer and every RNG state of a run (Python, numpy, torch and the env's).

At an episode boundary these, the agent and the trainer's counters are the whole state of
a run, so restoring them continues it exactly (``Trainer``; the file layout:
:mod:`prsa_cli.agents.checkpoint`). An env whose next episode depends on more than its
``np_random`` (other generators, counters, a curriculum) exposes
``get_checkpoint_state() -> dict`` and ``set_checkpoint_state(dict)`` on its unwrapped env
(plain data: tensors, numbers, str).
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import Tensor

from prsa_cli.agents import checkpoint as ckpt
from prsa_cli.agents.buffer import ReplayBuffer, rng_state, set_rng_state


def rng_states(trainer_rng: np.random.Generator, env: gym.Env[Any, Any]) -> dict[str, Any]:
    """Every RNG state of a run: Python's ``random``, the trainer's numpy generator (its warm-up
    actions), torch's global generator and the env's (the agent and buffer save their own)."""
    return {
        "python": random.getstate(),
        "numpy_trainer": rng_state(trainer_rng),
        "torch": torch.get_rng_state(),
        "env": _env_state(env),
    }


def restore_rng_states(
    state: Mapping[str, Any], trainer_rng: np.random.Generator, env: gym.Env[Any, Any]
) -> None:
    """Put back what :func:`rng_states` saved."""
    random.setstate(_as_tuple(state["python"]))
    set_rng_state(trainer_rng, dict(state["numpy_trainer"]))
    torch.set_rng_state(state["torch"])
    _set_env_state(env, state["env"])


def restore_buffer(buffer: ReplayBuffer, state: Mapping[str, Any]) -> None:
    """Load a buffer's ``state_dict`` as a checkpoint stores it (its arrays as tensors)."""
    buffer.load_state_dict({k: (ckpt.to_numpy(v) if isinstance(v, Tensor) else v) for k, v in state.items()})


def _env_state(env: gym.Env[Any, Any]) -> dict[str, Any]:
    base = env.unwrapped
    getter = getattr(base, "get_checkpoint_state", None)
    if callable(getter):
        return {"custom": getter()}
    return {"np_random": rng_state(base.np_random)}


def _set_env_state(env: gym.Env[Any, Any], state: Mapping[str, Any]) -> None:
    base = env.unwrapped
    if "custom" in state:
        base.set_checkpoint_state(state["custom"])  # type: ignore[attr-defined]
        return
    gen = np.random.Generator(np.random.PCG64())
    set_rng_state(gen, dict(state["np_random"]))
    base.np_random = gen


def _as_tuple(x: Any) -> Any:
    """Python's random state back to nested tuples (containers may come back as lists)."""
    if isinstance(x, list | tuple):
        return tuple(_as_tuple(v) for v in x)
    return x
