"""Does the bias broadcast that ``torch.baddbmm`` copies into its output cost what the profiler
says? The critics' ``EnsembleLinear`` layers, as in ``prsa_cli.agents.networks``
(``baddbmm(bias, x, W)``), against the same layers as ``bmm(x, W).add_(bias)``, which writes
the product first and adds the bias after: the same agent's update, side by side in one process.

    python benchmarks/bias_in_matmul.py [--hidden 256] [--threads 2] [--rounds 12] [--updates 150]

The agent is ``prsa bench train``'s SAC (``bench_agent_config``: batch 256), learning from a
buffer of random transitions. The script checks whether both train the same parameters to
the bit over ``--check`` updates, then times them in alternating rounds (wall time, denormals
flushed as in training) and prints the medians and the median of the per-round ratios.
"""

from __future__ import annotations

import argparse
import copy
import time
import types

import torch
from torch import Tensor

from prsa_cli.agents.buffer import add_random_transitions
from prsa_cli.agents.factory import build_agent
from prsa_cli.agents.networks import EnsembleLinear
from prsa_cli.bench.train import bench_agent_config
from prsa_cli.bench.update_ab import compare_updates, report


def _bias_after_product(self: EnsembleLinear, x: Tensor) -> Tensor:
    m = x.shape[0]
    weight, bias = (self.weight, self.bias) if m == self.weight.shape[0] else (self.weight[:m], self.bias[:m])
    return torch.bmm(x, weight).add_(bias)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--hidden", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--updates", type=int, default=150)
    parser.add_argument("--check", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    config = bench_agent_config("sac", args.hidden, args.threads, warmup=1000)
    obs_dim, act_dim = 42, 2  # the bench env's PRSA observation and (v, ω)
    in_matmul = build_agent(config, obs_dim, act_dim, 0)
    after = copy.deepcopy(in_matmul)
    patched = 0
    for name in ("critic", "critic_target"):
        for module in after.modules[name].modules():
            if isinstance(module, EnsembleLinear):
                module.forward = types.MethodType(_bias_after_product, module)  # type: ignore[method-assign]
                patched += 1
    assert patched == 6, patched  # 3 layers in each of the two critics' ensembles
    buffers = [add_random_transitions(a.make_buffer(100_000, 0), 20_000) for a in (in_matmul, after)]
    result = compare_updates(
        [in_matmul, after], buffers, args.check, args.rounds, args.updates, clock=time.perf_counter
    )
    print(
        f"sac {args.hidden}x2, batch 256, {args.threads} thread(s): parameters after {args.check} "
        f"updates {'bit-identical' if result.same else 'differ'}"
    )
    report(result, ("baddbmm(bias, x, W)", "bmm(x, W).add_(bias)"))


if __name__ == "__main__":
    main()
