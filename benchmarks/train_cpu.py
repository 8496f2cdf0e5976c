"""CPU seconds of the first N env steps of one of our agents in `prsa bench learn`'s setup
(its spec configuration, one thread), and a hash of every network parameter at the end.

    PYTHONPATH=<tree> python benchmarks/train_cpu.py sac|irsac|itd3 [STEPS]

Run it from two trees in alternation to compare two versions of the code: the hashes say
whether they trained the same networks to the bit, the CPU seconds (process time, so a
busy neighbour on a shared VM costs less than in wall time) what each took.
"""

from __future__ import annotations

import argparse
import hashlib
import time


def main() -> None:
    import prsa_cli.bench.learn as bench

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("agent", choices=sorted(bench.OURS))
    parser.add_argument("steps", type=int, nargs="?", default=14_000)
    args = parser.parse_args()
    bench.pin_one_thread()
    trainer = bench.our_trainer(args.agent, args.steps)
    start = time.process_time()
    trainer.run(until=args.steps)
    cpu_s = time.process_time() - start
    digest = hashlib.sha256()
    for module in trainer.agent.modules.values():
        for p in module.parameters():
            digest.update(p.detach().numpy().tobytes())
    print(f"{args.agent}: {args.steps} env steps in {cpu_s:.2f} CPU s; parameters {digest.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
