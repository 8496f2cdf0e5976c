"""Milliseconds per SAC update in eager mode and under ``torch.compile`` of the whole
``SAC.update`` (default config, one thread, denormals flushed), from a real replay buffer
after 2000 env steps of ``prsa bench learn``'s SAC configuration.

    python benchmarks/compile_update.py eager|compile

Run the two modes one after the other on a quiet machine. The NaN guard is switched off in
both modes: its ``item()`` would split the compiled graph at every loss.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import torch


def main() -> None:
    import prsa_cli.agents.sac as sac_module
    import prsa_cli.bench.learn as bench

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("mode", choices=["eager", "compile"])
    parser.add_argument("--updates", type=int, default=200)
    args = parser.parse_args()
    bench.pin_one_thread()
    torch.set_flush_denormal(True)
    trainer = bench.our_trainer("sac", 2000)
    trainer.run(until=2000)
    agent, buffer = trainer.agent, trainer.buffer
    monkey: Any = sac_module
    monkey.check_finite = lambda *args: None
    update = torch.compile(agent.update) if args.mode == "compile" else agent.update
    batches = [buffer.sample(trainer.config.batch_size) for _ in range(8)]
    start = time.perf_counter()
    for i in range(10):
        update(batches[i % 8], i)
    print(f"{args.mode}: first 10 updates (compile included) {time.perf_counter() - start:.1f} s")
    for _ in range(4):
        start = time.perf_counter()
        for i in range(args.updates):
            update(batches[i % 8], i)
        print(f"{args.mode}: {(time.perf_counter() - start) / args.updates * 1e3:.2f} ms per update")


if __name__ == "__main__":
    main()
