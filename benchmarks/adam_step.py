"""Milliseconds per gradient update with the agents' FusedAdam against torch.optim.Adam(fused=True).

    python benchmarks/adam_step.py sac|irsac|td3 [--rounds 16] [--updates 200] [--check 300]

One process, one thread, denormals flushed as in training. Two copies of the same agent
(its default config, 42 observation values, 2 actions) learn from two copies of one replay
buffer of random transitions; one copy steps with ``torch.optim.Adam``, the other with
``prsa_cli.agents.optim.FusedAdam``. First both take ``--check`` updates and the script
checks that every parameter is the same to the bit; then rounds of ``--updates`` updates
alternate between the two (which goes first alternates too), so drift in the machine's speed
hits both alike. Prints each round, the medians and the median of the per-round ratios.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch


def main() -> None:
    from prsa_cli.agents.base import flush_denormals
    from prsa_cli.agents.buffer import add_random_transitions
    from prsa_cli.agents.config import IRSACConfig, SACConfig, TD3Config
    from prsa_cli.agents.factory import build_agent
    from prsa_cli.agents.optim import FusedAdam

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("agent", choices=["sac", "irsac", "td3"])
    parser.add_argument("--rounds", type=int, default=16)
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--check", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    config = {"sac": SACConfig, "irsac": IRSACConfig, "td3": TD3Config}[args.agent]()
    obs_dim, act_dim = 42, 2
    ours = build_agent(config, obs_dim, act_dim, 0)
    buffer = ours.make_buffer(10_000, 0)
    add_random_transitions(buffer, 5000)
    torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # Adam.step as torch wraps it in use
    reference, reference_buffer = copy.deepcopy(ours), copy.deepcopy(buffer)
    optimizers = [name for name, value in vars(reference).items() if isinstance(value, FusedAdam)]
    for name in optimizers:
        getattr(reference, name).__class__ = torch.optim.Adam  # the same state, torch's own step

    with flush_denormals():
        for i in range(args.check):
            reference.learn(reference_buffer, i)
            ours.learn(buffer, i)
        same = all(
            torch.equal(p, q)
            for name, module in ours.modules.items()
            for p, q in zip(module.parameters(), reference.modules[name].parameters(), strict=True)
        )
        print(f"{args.agent}: optimizers {', '.join(optimizers)}; parameters after {args.check} updates "
              f"{'bit-identical' if same else 'DIFFER'}")  # fmt: skip

        def ms_per_update(agent: object, buf: object, first: int) -> float:
            start = time.process_time()
            for i in range(args.updates):
                agent.learn(buf, first + i)  # type: ignore[attr-defined]
            return (time.process_time() - start) / args.updates * 1e3

        adam_ms: list[float] = []
        fused_ms: list[float] = []
        for r in range(args.rounds):
            first = args.check + r * args.updates
            if r % 2:
                adam_ms.append(ms_per_update(reference, reference_buffer, first))
                fused_ms.append(ms_per_update(ours, buffer, first))
            else:
                fused_ms.append(ms_per_update(ours, buffer, first))
                adam_ms.append(ms_per_update(reference, reference_buffer, first))
    print("torch.optim.Adam ms:", " ".join(f"{v:.2f}" for v in adam_ms))
    print("FusedAdam ms:       ", " ".join(f"{v:.2f}" for v in fused_ms))
    ratios = np.array(fused_ms) / np.array(adam_ms)
    print(f"median {np.median(adam_ms):.3f} -> {np.median(fused_ms):.3f} ms; "
          f"median of the round ratios {np.median(ratios):.3f}")  # fmt: skip
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
