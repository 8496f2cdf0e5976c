"""What every agent shares: the ``Agent`` protocol the trainer drives, the NaN guard,
Polyak averaging and the float mode training runs in (the optimizer: ``optim.py``)."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from prsa_cli.agents.buffer import ReplayBatch, ReplayBuffer
from prsa_cli.errors import TrainingError


class Agent(Protocol):
    """An off-policy agent acting on [-1, 1]^A (the trainer rescales to the env's bounds)."""

    def act(self, obs: NDArray[Any], deterministic: bool = False) -> NDArray[np.float32]:
        """One action for one observation; ``deterministic`` gives the evaluation action."""
        ...

    def update(self, batch: ReplayBatch, update_index: int) -> dict[str, Tensor]:
        """One gradient update; returns detached scalar tensors keyed ``losses/...``, ``charts/...``."""
        ...

    def make_buffer(self, capacity: int, seed: int) -> ReplayBuffer:
        """The replay buffer this agent learns from (n-step returns, priorities: its choice)."""
        ...

    def learn(self, buffer: ReplayBuffer, update_index: int) -> dict[str, Tensor]:
        """Sample a batch from ``buffer``, take one :meth:`update`, and do whatever the agent's
        replay needs afterwards (e.g. new priorities); returns the update's metrics."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Every module, optimizer and generator state, as tensors and plain containers."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    @property
    def modules(self) -> dict[str, nn.Module]:
        """The named networks (for inspection, tests and parameter comparison)."""
        ...


def check_finite(name: str, value: Tensor, update_index: int) -> None:
    """Raise :class:`TrainingError` if ``value`` is NaN or infinite (the NaN guard).

    Called before each optimizer step, so the networks in memory stay finite.
    """
    finite = math.isfinite(value.item()) if value.dim() == 0 else bool(torch.isfinite(value).all())
    if not finite:  # a scalar loss: one op instead of three (isfinite, all, item)
        raise TrainingError(
            f"non-finite loss '{name}' = {value.detach().reshape(-1)[0].item()} at gradient update "
            f"{update_index}; training stopped and the last good checkpoint is kept. Check the reward "
            "and observation for NaN/inf values, or lower the learning rate."
        )


@torch.no_grad()
def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """target ← (1 - τ)·target + τ·online (Polyak averaging), parameter by parameter."""
    for t_param, o_param in zip(target.parameters(), online.parameters(), strict=True):
        t_param.lerp_(o_param, tau)


def obs_tensor(obs: NDArray[Any]) -> Tensor:
    """A single observation as a (1, obs_dim) float32 tensor (no copy when already float32)."""
    return torch.as_tensor(np.asarray(obs, dtype=np.float32)).unsqueeze(0)


@contextlib.contextmanager
def flush_denormals() -> Iterator[None]:
    """Within the block, this thread flushes denormal floats (below 2^-126 in float32) to
    zero, as inputs and as results (x86 FTZ/DAZ), then returns to IEEE mode.

    Why: a weight whose gradient stays zero (a dead ReLU unit) keeps an Adam second moment
    that decays by β2 = 0.999 per update, so it spends about 16 000 updates in the denormal
    range, where x86 arithmetic takes a slow path. After 48k env steps in IEEE mode, 25.7 %
    of IRSAC's Adam moments and 8.0 % of SAC's were denormal, and the runs took 1.17× and
    1.09× as long as flushed ones (``benchmarks/denormals.py``; docs/agents.md). Such a
    moment is far below eps² = 1e-16, where eps = 1e-8 dominates Adam's denominator, and a
    denormal first moment moves a weight by less than lr·1e-30, far below the rounding step
    of any weight of normal size: the parameters of the runs measured with and without the
    flush were bit-identical. XLA flushes denormals on CPU, so SBX already runs this way.

    Only the calling thread is switched: with ``threads > 1`` torch's worker threads keep
    the mode of the thread that created them (deterministic for a given thread count, as
    the results are).
    """
    supported = torch.set_flush_denormal(True)
    try:
        yield
    finally:
        if supported:
            torch.set_flush_denormal(False)
