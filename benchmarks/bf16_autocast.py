"""A lever outside issue 12's rules, measured so that users know what it is worth: the same
update with its matmuls and convolutions in bfloat16 (``torch.autocast("cpu", torch.bfloat16)``:
weights, gradients and Adam stay float32), against the float32 update the project trains with.

    python benchmarks/bf16_autocast.py [--agent sac|itd3] [--hidden 256] [--threads 2]
                                       [--rounds 8] [--updates 100]

The agent is ``prsa bench train``'s (``bench_agent_config``: SB3's SAC settings, batch 256;
``itd3`` is issue 12's reference ITD3-CLN, CLN 16/32 over the raw 190-beam scan), with obs
and action sizes of its bench env, learning from a buffer of random transitions. Both copies
start equal; rounds of updates alternate between them (wall time, denormals flushed as in
training). It prints each version's ms per update, the median of the per-round ratios, and
how far the two copies' parameters have drifted apart by the end.

bfloat16 keeps 8 bits of mantissa, so this is a different computation, not a faster way to
the same numbers; on a CPU without native bfloat16 matmuls (AMX or AVX512-BF16) it is slower.
The project does not use it: see docs/agents.md, "Levers outside the issue's rules".
"""

from __future__ import annotations

import argparse
import copy
import time
from typing import Any

import torch

from prsa_cli.agents.buffer import add_random_transitions
from prsa_cli.agents.factory import build_agent
from prsa_cli.bench.train import bench_agent_config, make_bench_env
from prsa_cli.bench.update_ab import Learner, compare_updates, report


class _InBfloat16:
    """An agent whose every update runs under CPU autocast to bfloat16."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.modules = agent.modules

    def learn(self, buffer: Any, update_index: int) -> dict[str, torch.Tensor]:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out: dict[str, torch.Tensor] = self.agent.learn(buffer, update_index)
        return out


def _largest_relative_gap(a: Any, b: Any) -> float:
    gaps = [
        float((p - q).detach().norm() / p.detach().norm().clamp_min(1e-12))
        for name, module in a.modules.items()
        for p, q in zip(module.parameters(), b.modules[name].parameters(), strict=True)
    ]
    return max(gaps)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agent", choices=["sac", "itd3"], default="sac")
    parser.add_argument("--hidden", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--check", type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    config = bench_agent_config(args.agent, args.hidden, args.threads, warmup=1000)
    env, label = make_bench_env(args.agent)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    fp32 = build_agent(config, obs_dim, act_dim, 0)
    bf16 = copy.deepcopy(fp32)
    agents: list[Learner] = [fp32, _InBfloat16(bf16)]
    buffers = [add_random_transitions(a.make_buffer(100_000, 0), 20_000) for a in (fp32, bf16)]
    result = compare_updates(
        agents,
        buffers,
        args.check,
        args.rounds,
        args.updates,
        clock=time.perf_counter,
    )
    print(
        f"{args.agent} {args.hidden}x2, batch 256, {args.threads} thread(s), {label}: after "
        f"{args.check + args.rounds * args.updates} updates each, the largest relative gap between "
        f"the two copies' parameters is {_largest_relative_gap(fp32, bf16):.2e}"
    )
    report(result, ("float32", "bfloat16"))


if __name__ == "__main__":
    main()
