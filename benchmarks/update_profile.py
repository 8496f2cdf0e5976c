"""Where one gradient update's time goes, op by op: torch's profiler over the updates of
``prsa bench train``'s loop, grouped by op and input shapes.

    python benchmarks/update_profile.py [--agent sac|irsac|itd3] [--hidden 256] [--threads 2]
                                        [--steps 100] [--top 25]

The setup is ``prsa bench train``'s (``bench_agent_config``: SB3's SAC settings, batch 256,
one update per env step, on the agent's bench env), after 1000 random steps and 300 steps
of learning. It profiles ``--steps`` env steps (each one update) and prints the ops with the
most self time, their calls per update, mean time per call and input shapes; then the share
of all self time in the matrix products (``mm``, ``addmm``, ``bmm``, ``baddbmm``) and in the
convolutions. The profiler adds its own cost to every op, so the shares are the figures to
read, not the absolute times.
"""

from __future__ import annotations

import argparse

from torch.profiler import ProfilerActivity, profile

_MATMULS = {"aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm"}
_CONVOLUTIONS = {"aten::mkldnn_convolution", "aten::convolution_backward"}


def main() -> None:
    from prsa_cli.agents.trainer import Trainer
    from prsa_cli.bench.train import bench_agent_config, make_bench_env

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agent", choices=["sac", "irsac", "itd3"], default="sac")
    parser.add_argument("--hidden", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args()
    warmup = 1000
    config = bench_agent_config(args.agent, args.hidden, args.threads, warmup)
    env, label = make_bench_env(args.agent)
    trainer = Trainer(env, config, seed=0, total_steps=10**9)  # sets torch's thread count
    trainer.run(until=warmup + 300)
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        trainer.run(until=trainer.global_step + args.steps)
    events = prof.key_averages(group_by_input_shape=True)
    total_us = sum(e.self_cpu_time_total for e in events)
    print(
        f"{args.agent} {args.hidden}x2, batch 256, {args.threads} thread(s), {label}: "
        f"{total_us / args.steps / 1e3:.2f} ms of self time per step under the profiler"
    )
    print(f"{'op':<32} {'share':>6} {'calls/upd':>9} {'us/call':>8}  input shapes")
    for e in sorted(events, key=lambda e: -e.self_cpu_time_total)[: args.top]:
        print(
            f"{e.key[:32]:<32} {e.self_cpu_time_total / total_us:6.1%} {e.count / args.steps:9.1f} "
            f"{e.self_cpu_time_total / e.count:8.1f}  {str(e.input_shapes)[:70]}"
        )
    for name, ops in (("matrix products", _MATMULS), ("convolutions", _CONVOLUTIONS)):
        share = sum(e.self_cpu_time_total for e in events if e.key in ops) / total_us
        print(f"share of self time in {name}: {share:.1%}")


if __name__ == "__main__":
    main()
