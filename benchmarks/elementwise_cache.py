"""Why the small elementwise ops of a training update cost more than they do in a loop: the
same op on a (2, 256, 256) float32 tensor (one ensemble layer's activations at batch 256,
0.5 MiB), once on inputs that stay in cache ("hot") and once cycling through 64 different
inputs (32 MiB, more than the L2 cache holds: "cold", as in an update, whose activations
come and go).

    python benchmarks/elementwise_cache.py [--threads 1,2] [--calls 1000]

For each thread count it prints µs per call of ReLU's backward (``threshold_backward``), an
add and a clone, hot and cold, and, for scale, the batched matmul of one 256×256 layer of a
two-member ensemble.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch

_SHAPE = (2, 256, 256)
_COLD = 64  # distinct inputs cycled through: 64 × 0.5 MiB = 32 MiB


def _us_per_call(fn: Callable[[int], object], calls: int) -> float:
    for i in range(100):
        fn(i)
    start = time.perf_counter()
    for i in range(calls):
        fn(i)
    return (time.perf_counter() - start) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--calls", type=int, default=1000)
    args = parser.parse_args()
    torch.manual_seed(0)
    grads = [torch.randn(_SHAPE) for _ in range(_COLD)]
    outs = [torch.randn(_SHAPE).relu_() for _ in range(_COLD)]
    weight = torch.randn(_SHAPE)
    ops: dict[str, Callable[[torch.Tensor, torch.Tensor], object]] = {
        "threshold_backward": lambda g, y: torch.ops.aten.threshold_backward(g, y, 0.0),
        "add": torch.add,
        "clone": lambda g, _: g.clone(),
    }
    for threads in (int(t) for t in args.threads.split(",")):
        torch.set_num_threads(threads)
        parts = []
        for name, op in ops.items():

            def on_hot(i: int, op: Callable[[torch.Tensor, torch.Tensor], object] = op) -> object:
                return op(grads[0], outs[0])

            def on_cold(i: int, op: Callable[[torch.Tensor, torch.Tensor], object] = op) -> object:
                return op(grads[i % _COLD], outs[(i + 7) % _COLD])

            hot, cold = _us_per_call(on_hot, args.calls), _us_per_call(on_cold, args.calls)
            parts.append(f"{name} {hot:.1f} hot / {cold:.1f} cold")
        bmm = _us_per_call(lambda i: torch.bmm(grads[i % _COLD], weight), args.calls)
        print(f"{threads} thread(s), µs per call: " + "; ".join(parts) + f"; bmm (cold) {bmm:.1f}")


if __name__ == "__main__":
    main()
