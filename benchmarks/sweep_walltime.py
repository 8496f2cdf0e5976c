"""Wall time of a 4-job sweep on the local pool against the same 4 jobs run one after another.

    python benchmarks/sweep_walltime.py                 # 2 configurations × 2 seeds, 2000 steps each
    python benchmarks/sweep_walltime.py --steps 5000 --repeat 2

"One after another" is ``prsa train`` (one process, the jobs in turn); "pool" is
``prsa sweep`` with its default pool (CPUs // threads workers). Each measurement uses a
fresh store, so nothing is skipped, and both commands run as subprocesses from start to
end (imports, store creation, training, the final uploads). The load average of the
machine is printed with each number: on a shared machine the ratio means more than the
absolute times.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPEC = """
version = 1

[experiments.bench4]
description = "sweep wall-time benchmark: 2 configurations x 2 seeds"
seeds = [0, 1]
env = {{ world = "train", max_episode_steps = 200 }}
evaluation = {{ envs = ["train"], episodes = 5 }}

[experiments.bench4.algorithm]
kind = "irsac"
actor_hidden = [64, 64]
critic_hidden = [64, 64]
batch_size = 64
learning_starts = 500

[experiments.bench4.training]
total_steps = {steps}
eval_every = {eval_every}
eval_episodes = 5
checkpoint_every = {eval_every}
milestones = []

[[experiments.bench4.configurations]]
name = "r1"
reward = {{ kind = "r1" }}

[[experiments.bench4.configurations]]
name = "r2"
reward = {{ kind = "r2" }}
"""


def _cpu_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # includes the sweep's joined workers
    return usage.ru_utime + usage.ru_stime


def _run(label: str, args: list[str], spec: Path, folder: Path) -> tuple[float, float]:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["PRSA_RUNS_DIR"] = str(folder / label / "runs")
    cmd = [sys.executable, "-m", "prsa_cli.cli.app", *args, str(spec), "--exp", "bench4"]
    load = os.getloadavg()[0]
    cpu0, t0 = _cpu_children(), time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - cpu0
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    end = os.getloadavg()[0]
    print(
        f"  {label:<22} {wall:8.1f} s wall, {cpu:6.1f} s CPU (load average {load:.1f} -> {end:.1f})",
        flush=True,
    )
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per job")
    parser.add_argument("--repeat", type=int, default=1, help="measurements of each")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="prsa-sweep-bench-") as tmp:
        folder = Path(tmp)
        spec = folder / "bench4.toml"
        spec.write_text(SPEC.format(steps=args.steps, eval_every=max(args.steps // 2, 1)))
        print(f"4 jobs (2 configurations × 2 seeds) of {args.steps} env steps, {os.cpu_count()} CPUs")
        rows: list[tuple[tuple[float, float], tuple[float, float]]] = []
        for i in range(args.repeat):
            sequential = _run(f"one after another #{i + 1}", ["train"], spec, folder)
            pooled = _run(f"local pool #{i + 1}", ["sweep"], spec, folder)
            rows.append((sequential, pooled))
        print(
            "\n| run | one after another (prsa train) wall / CPU [s] | local pool (prsa sweep) | speed-up |"
        )
        print("|---|---|---|---|")
        for i, ((seq, seq_cpu), (pool, pool_cpu)) in enumerate(rows, 1):
            print(f"| {i} | {seq:.1f} / {seq_cpu:.1f} | {pool:.1f} / {pool_cpu:.1f} | {seq / pool:.2f}× |")


if __name__ == "__main__":
    main()
