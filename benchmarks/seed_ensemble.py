"""The lever "train S seeds of one configuration in one process, as one batched ensemble":
is one ``SeedEnsemble`` update (``prsa_cli/agents/seed_ensemble.py``) cheaper than S
separate ``SAC.update`` calls?

    python benchmarks/seed_ensemble.py [--seeds 1,3,5] [--agents sac,irsac] [--rounds 6] [--updates 100]

For each agent (the default ``SACConfig`` / ``IRSACConfig``: batch 128, 128×2) and each S,
it first checks that the two sides compute the same update (the largest weight difference
after 30 updates of S separate agents and of their ensemble, on the same batches: float32
rounding, the actor's matmul kernel differs), then times, side by side in one process and
in alternating rounds, S separate updates against one ensembled update on the same batches,
in CPU time with one thread. It measures the update only (no env steps, no acting).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from prsa_cli.agents.buffer import ReplayBatch
from prsa_cli.agents.config import IRSACConfig, SACConfig
from prsa_cli.agents.sac import SAC
from prsa_cli.agents.seed_ensemble import SeedEnsemble

OBS_DIM, ACT_DIM = 44, 2
CONFIGS = {"sac": SACConfig, "irsac": IRSACConfig}

SeedEnsembleSAC = SeedEnsemble  # the prototype's name (tests/agents/test_seed_ensemble_bench.py)


def make_agents(config: SACConfig | IRSACConfig, seeds: list[int]) -> list[SAC]:
    """One ``SAC`` per seed, its networks drawn from torch's RNG seeded with the seed."""
    agents = []
    for seed in seeds:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            agents.append(SAC(config, OBS_DIM, ACT_DIM, seed))
    return agents


def random_batch(B: int, rng: np.random.Generator) -> ReplayBatch:
    def t(*shape: int) -> torch.Tensor:
        return torch.from_numpy(rng.random(shape, dtype=np.float32))

    return ReplayBatch(
        t(B, OBS_DIM), t(B, ACT_DIM) * 2 - 1, t(B), t(B, OBS_DIM),
        torch.zeros(B), torch.full((B,), 0.99), torch.ones(B), torch.zeros(B),
    )  # fmt: skip


def max_weight_difference(agents: list[SAC], ens: SeedEnsemble) -> float:
    """Largest |Δ| between each agent's parameters and its member's in ``ens``."""
    copies = make_agents(agents[0].config, list(range(len(agents))))
    ens.store(copies)
    worst = 0.0
    for a, b in zip(agents, copies, strict=True):
        for name, module in a.modules.items():
            for p, q in zip(module.parameters(), b.modules[name].parameters(), strict=True):
                worst = max(worst, float((p - q).detach().abs().max()))
        worst = max(worst, float((a.log_alpha - b.log_alpha).detach().abs()))
    return worst


def check_equivalence(S: int, updates: int = 30, config: SACConfig | IRSACConfig | None = None) -> float:
    """Largest |Δweight| between S separate agents and their ensemble after ``updates``
    updates on the same batches (each seed's noise from its own generator on both sides)."""
    agents = make_agents(config or SACConfig(), list(range(S)))
    ens = SeedEnsembleSAC.from_agents(agents)
    rngs = [np.random.default_rng(100 + s) for s in range(S)]
    B = agents[0].config.batch_size
    for i in range(updates):
        batches = [random_batch(B, rng) for rng in rngs]
        for agent, batch in zip(agents, batches, strict=True):
            agent.update(batch, i)
        ens.update(batches, i)
    return max_weight_difference(agents, ens)


def time_one(kind: str, S: int, rounds: int, updates: int) -> dict[str, list[float]]:
    config = CONFIGS[kind]()
    agents = make_agents(config, list(range(S)))
    ens = SeedEnsemble.from_agents(make_agents(config, list(range(S))))
    rng = np.random.default_rng(1)
    pool = [[random_batch(config.batch_size, rng) for _ in range(S)] for _ in range(8)]

    def separate(n: int) -> None:
        for i in range(n):
            for agent, batch in zip(agents, pool[i % 8], strict=True):
                agent.update(batch, i)

    def ensembled(n: int) -> None:
        for i in range(n):
            ens.update(pool[i % 8], i)

    separate(10)
    ensembled(10)
    times: dict[str, list[float]] = {"separate": [], "ensemble": []}
    for r in range(rounds):
        for name, fn in (("separate", separate), ("ensemble", ensembled))[:: 1 if r % 2 == 0 else -1]:
            start = time.process_time()
            fn(updates)
            times[name].append((time.process_time() - start) / updates * 1e3)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seeds", default="1,3,5", help="ensemble sizes S, comma-separated")
    parser.add_argument("--agents", default="sac,irsac")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--updates", type=int, default=100)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for kind in args.agents.split(","):
        for S in (int(s) for s in args.seeds.split(",")):
            torch.manual_seed(0)
            d = check_equivalence(S, 30, CONFIGS[kind]())
            times = time_one(kind, S, args.rounds, args.updates)
            med = {k: float(np.median(v)) for k, v in times.items()}
            for k, v in times.items():
                rounds = " / ".join(f"{x:.2f}" for x in v)
                print(f"{kind} S={S} {k}: {rounds} ms CPU per update of all {S} (median {med[k]:.2f})")
            print(
                f"{kind} S={S}: ensemble / separate {med['ensemble'] / med['separate']:.3f}; "
                f"max |Δweight| against separate agents after 30 updates {d:.2e}"
            )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
