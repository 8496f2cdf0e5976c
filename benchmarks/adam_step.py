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

import torch


def main() -> None:
    from prsa_cli.agents.buffer import add_random_transitions
    from prsa_cli.agents.config import IRSACConfig, SACConfig, TD3Config
    from prsa_cli.agents.factory import build_agent
    from prsa_cli.agents.optim import FusedAdam
    from prsa_cli.bench.update_ab import Comparison, compare_updates, report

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

    result = compare_updates(
        [ours, reference], [buffer, reference_buffer], args.check, args.rounds, args.updates
    )
    print(f"{args.agent}: optimizers {', '.join(optimizers)}; parameters after {args.check} updates "
          f"{'bit-identical' if result.same else 'DIFFER'}")  # fmt: skip
    report(Comparison(result.same, (result.ms[1], result.ms[0])), ("torch.optim.Adam", "FusedAdam"))
    if not result.same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
