"""Where one env step of ``prsa bench train`` goes, for our SAC: the policy's action, the env
step, the gradient update and the rest of the loop, in ms per step, at a given thread count.

    python benchmarks/step_breakdown.py [--threads 2] [--hidden 256] [--rounds 3] [--steps 300]

The setup is ``prsa bench train``'s (``bench_agent_config``: batch 256, one update per step,
SB3's settings, on ``prsa/MaplessNav-v0``, world ``train``, PRSA, R1), after 1000 random
steps. Each part is timed by wrapping the agent's ``act`` and ``learn`` and the env's
``step`` with a wall clock; "other" is the rest of the trainer's loop (replay insertion,
episode bookkeeping). Run it at ``--threads 1`` and ``--threads 2`` one after the other to
see which parts gain from the second thread.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any


def _timed(obj: Any, name: str, totals: dict[str, float], key: str) -> None:
    inner: Callable[..., Any] = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    setattr(obj, name, wrapper)


def main() -> None:
    from prsa_cli.agents.trainer import Trainer
    from prsa_cli.bench.train import bench_agent_config, make_bench_env

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--hidden", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    warmup = 1000
    config = bench_agent_config("sac", args.hidden, args.threads, warmup)
    env, label = make_bench_env("sac")
    trainer = Trainer(env, config, seed=0, total_steps=10**9)  # sets torch's thread count
    trainer.run(until=warmup + 5)
    totals = {"act": 0.0, "env": 0.0, "learn": 0.0}
    _timed(trainer.agent, "act", totals, "act")
    _timed(trainer.env, "step", totals, "env")
    _timed(trainer.agent, "learn", totals, "learn")
    print(f"sac {args.hidden}x2, batch 256, {args.threads} thread(s), {label}; ms per env step:")
    for r in range(args.rounds):
        totals.update(dict.fromkeys(totals, 0.0))
        start = time.perf_counter()
        trainer.run(until=trainer.global_step + args.steps)
        total = time.perf_counter() - start
        parts = " ".join(f"{k} {v / args.steps * 1e3:.2f}" for k, v in totals.items())
        other = (total - sum(totals.values())) / args.steps * 1e3
        ms = total / args.steps * 1e3
        print(f"round {r + 1}: {args.steps / total:.1f} steps/s, total {ms:.2f}: {parts} other {other:.2f}")


if __name__ == "__main__":
    main()
