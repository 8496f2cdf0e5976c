"""Milliseconds per gradient update of one agent with its default config, on one thread.

    OMP_NUM_THREADS=1 python benchmarks/update_time.py irsac [--updates 300]

The replay buffer holds 5000 random transitions of the PRSA observation's size (42 values,
2 actions): the update's arithmetic does not depend on the values. To compare two versions of
the code, run it in alternation from each tree (``PYTHONPATH=<tree>``) and compare the runs
pair by pair; docs/agents.md quotes it that way.
"""

from __future__ import annotations

import argparse
import time

import torch


def main() -> None:
    from prsa_cli.agents.buffer import add_random_transitions
    from prsa_cli.agents.config import IRSACConfig, SACConfig, TD3Config
    from prsa_cli.agents.factory import build_agent

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("agent", choices=["sac", "irsac", "td3"])
    parser.add_argument("--updates", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    config = {"sac": SACConfig, "irsac": IRSACConfig, "td3": TD3Config}[args.agent]()
    obs_dim, act_dim = 42, 2
    agent = build_agent(config, obs_dim, act_dim, 0)
    buffer = agent.make_buffer(10_000, 0)
    add_random_transitions(buffer, 5000)
    for i in range(50):  # warm-up: allocator, optimizer state
        agent.learn(buffer, i)
    start = time.perf_counter()
    for i in range(args.updates):
        agent.learn(buffer, 50 + i)
    ms = (time.perf_counter() - start) / args.updates * 1e3
    print(f"{args.agent}: {ms:.2f} ms per update ({args.updates} updates, batch {config.batch_size})")


if __name__ == "__main__":
    main()
