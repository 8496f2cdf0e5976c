"""CPU milliseconds per IRSAC update, ``intrinsic_at`` = "update" against "collection", in alternation.

    OMP_NUM_THREADS=1 python docs/agents/rin_at_collection_ab.py [--rounds 16] [--updates 25]

Both agents have the default IRSACConfig (128x2, batch 128, icm_batch_size 32) on the PRSA
observation's size (42 values, 2 actions) and start from 5000 random transitions. Before every
update ``train_every`` (2) new random transitions are added, as in the trainer, so "collection"
also pays for scoring them. The rounds alternate the two variants (which goes first flips each
round). The clock is the process's CPU time (other jobs on a loaded machine disturb it less than
the wall clock) over the adds and the updates. docs/agents/rin-at-collection.md quotes it.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

OBS_DIM, ACT_DIM = 42, 2


@dataclass
class Variant:
    agent: Any
    buffer: Any
    train_every: int
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(1))
    n_updates: int = 0
    ms: list[float] = field(default_factory=list)

    def block(self, n: int, timed: bool = True) -> None:
        """``n`` updates, each after ``train_every`` new transitions; CPU ms per update."""
        start = time.process_time()
        for _ in range(n):
            for _ in range(self.train_every):
                obs, next_obs = (self.rng.random(OBS_DIM).astype(np.float32) for _ in range(2))
                action = self.rng.uniform(-1, 1, ACT_DIM).astype(np.float32)
                self.buffer.add(obs, action, float(self.rng.random()), next_obs, False, False)
            self.agent.learn(self.buffer, self.n_updates)
            self.n_updates += 1
        if timed:
            self.ms.append((time.process_time() - start) / n * 1e3)


def main() -> None:
    from prsa_cli.agents.base import flush_denormals
    from prsa_cli.agents.buffer import add_random_transitions
    from prsa_cli.agents.config import IRSACConfig
    from prsa_cli.agents.factory import build_agent

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--rounds", type=int, default=16)
    parser.add_argument("--updates", type=int, default=25)
    args = parser.parse_args()
    torch.set_num_threads(1)
    variants: dict[str, Variant] = {}
    for name in ("update", "collection"):
        torch.manual_seed(0)
        config = IRSACConfig(intrinsic_at=name)
        agent = build_agent(config, OBS_DIM, ACT_DIM, 0)
        buffer = add_random_transitions(agent.make_buffer(100_000, 0), 5000)
        variants[name] = Variant(agent, buffer, config.train_every)

    with flush_denormals():  # as Trainer.run
        for v in variants.values():
            v.block(50, timed=False)  # warm-up: allocator, optimizer state, the first scoring
        for r in range(args.rounds):
            for v in list(variants.values())[:: 1 if r % 2 == 0 else -1]:
                v.block(args.updates)
    median = {name: statistics.median(v.ms) for name, v in variants.items()}
    for name, v in variants.items():
        rounds = ", ".join(f"{t:.2f}" for t in v.ms)
        print(f"{name:10s}: median {median[name]:.2f} ms CPU per update (rounds: {rounds})")
    ratios = [c / u for u, c in zip(variants["update"].ms, variants["collection"].ms, strict=True)]
    print(
        f"collection / update: {median['collection'] / median['update']:.3f} of the medians; "
        f"per round median {statistics.median(ratios):.3f} (range {min(ratios):.3f}-{max(ratios):.3f})"
    )


if __name__ == "__main__":
    main()
