"""Two versions of one agent's update, side by side in one process: do they train the same
bits, and how long does an update of each take? The harness for measuring a lever: give it
two copies of an agent (one with the lever, one without) and two copies of its buffer."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import Tensor, nn

from prsa_cli.agents.base import flush_denormals
from prsa_cli.agents.buffer import ReplayBuffer


class Learner(Protocol):
    """What the harness needs of an agent: an ``Agent``, or a wrapper that changes how it learns."""

    @property
    def modules(self) -> dict[str, nn.Module]: ...

    def learn(self, buffer: ReplayBuffer, update_index: int) -> dict[str, Tensor]: ...


def same_parameters(a: Learner, b: Learner) -> bool:
    """Every parameter of every module equal to the bit."""
    return all(
        torch.equal(p, q)
        for name, module in a.modules.items()
        for p, q in zip(module.parameters(), b.modules[name].parameters(), strict=True)
    )


@dataclass(frozen=True)
class Comparison:
    same: bool  # parameters bit-identical after the check updates
    ms: tuple[list[float], list[float]]  # ms per update of each version, one entry per round

    @property
    def median_round_ratio(self) -> float:
        """Median over rounds of (second version's time / first version's)."""
        return float(np.median(np.array(self.ms[1]) / np.array(self.ms[0])))


def compare_updates(
    agents: Sequence[Learner],
    buffers: Sequence[ReplayBuffer],
    check: int,
    rounds: int,
    updates: int,
    clock: Callable[[], float] = time.process_time,
) -> Comparison:
    """Both agents take ``check`` updates on their own buffer (equal copies), then the parameters
    are compared; then rounds of ``updates`` updates alternate between them, the first agent
    first in even rounds, so drift in the machine's speed hits both alike.

    ``clock`` is CPU time by default (a busy neighbour on a shared VM costs less than in wall
    time); with more than one torch thread it would add up every thread's time, spinning
    included, so pass ``time.perf_counter`` there. Denormals are flushed throughout, as in
    training (``Trainer``), so that both versions are timed as they would train."""
    with flush_denormals():
        for i in range(check):
            for agent, buffer in zip(agents, buffers, strict=True):
                agent.learn(buffer, i)
        same = same_parameters(agents[0], agents[1])
        ms: tuple[list[float], list[float]] = ([], [])
        for r in range(rounds):
            for k in (0, 1) if r % 2 == 0 else (1, 0):
                start = clock()
                for i in range(updates):
                    agents[k].learn(buffers[k], check + r * updates + i)
                ms[k].append((clock() - start) / updates * 1e3)
    return Comparison(same, ms)


def report(comparison: Comparison, labels: tuple[str, str]) -> None:
    """Each round's times, the medians and the median of the round ratios."""
    width = max(len(label) for label in labels)
    for label, times in zip(labels, comparison.ms, strict=True):
        print(f"{label + ' ms:':<{width + 4}}", " ".join(f"{v:.2f}" for v in times))
    a, b = (float(np.median(t)) for t in comparison.ms)
    print(f"median {a:.3f} -> {b:.3f} ms; median of the round ratios {comparison.median_round_ratio:.3f}")
