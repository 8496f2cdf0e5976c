"""The makespan of the release's jobs under today's order and longest first; and one real tiny sweep
in both orders.

    python benchmarks/sweep_schedule.py simulate [--seeds 5] [--workers 2]
    python benchmarks/sweep_schedule.py real [--steps 1000,1000,2000,4000] [--repeat 1]

``simulate`` is a computation, not a timing. Its jobs are what ``prsa sweep experiments.toml --all
--eval`` plans (each run once, a ``policy_from`` job after its source's job of the same seed), at
``--seeds`` seeds for every experiment that declares more than one (the planners' one-seed
experiments keep their one). A job's duration is its configuration's row of
docs/reproduction/cost.md divided by its 3 seeds (training wall + evaluation wall); a configuration
with no row there takes the sweep's own estimate from its spec (counted apart in the output). Then
list scheduling on ``--workers`` workers:

* today: one ``prsa sweep --exp E`` after another, in the file's order with each experiment after
  the ones it takes policies from, each experiment's jobs in spec order;
* one pool in spec order (the jobs wait for their sources, no barrier between experiments);
* one pool, longest first (``prsa sweep --all``);
* the lower bound: total / workers, or the longest chain of a source and its reuse.

``real`` runs ``prsa sweep`` on one experiment of 4 single-seed configurations whose training
lengths are ``--steps`` (spec order), in a fresh store each time, with ``--order spec`` and with
``--order longest``, alternately, and prints their wall times and the machine's load average.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from prsa_cli.experiments.spec import ExperimentSpec, experiment_names, load_experiment
from prsa_cli.experiments.sweep import JobState, SweepOptions, plan_sweep
from prsa_cli.experiments.sweep.schedule import dispatch_order, lower_bound, simulate

REPO = Path(__file__).resolve().parents[1]
COST_ROW = re.compile(
    r"^\| (\S+) \| (\S+) \| (\d+) \| (\d+) \| ([\d.]+) \| ([\d.]+) \| (\d+) \| ([\d.]+) \|$"
)


# =========================================================================== simulate
def release_specs(path: Path, seeds: int) -> list[ExperimentSpec]:
    """Every experiment of the file with ``[defaults] seeds`` = 0 .. seeds-1 (the one-seed
    experiments keep theirs). The seeds are changed in a copy of the file: ``--seed`` would not
    do, as a ``policy_from`` source is checked at the seeds its own experiment declares."""
    text = path.read_text()
    default = "[defaults]\nseeds = [0, 1, 2]\n"
    assert default in text, "experiments.toml's [defaults] seeds moved: update this script"
    copy = Path(tempfile.mkdtemp(prefix="prsa-release-")) / path.name
    for folder in ("maps", "tests"):  # the world files, as the spec names them
        (copy.parent / folder).symlink_to(path.parent / folder)
    copy.write_text(text.replace(default, f"[defaults]\nseeds = {list(range(seeds))}\n"))
    return [load_experiment(copy, name, check_files=False) for name in experiment_names(copy)]


def cost_rows(path: Path) -> dict[tuple[str, str], float]:
    """[s] per seed of each (MLflow experiment, configuration) of cost.md: (train + eval) / 3."""
    out = {}
    for line in path.read_text().splitlines():
        m = COST_ROW.match(line)
        if m and m[1] != "all":
            out[(m[1], m[2])] = (float(m[5]) + float(m[8])) * 60 / 3
    return out


def durations(states: Sequence[JobState], rows: dict[tuple[str, str], float]) -> tuple[list[float], float]:
    """Each job's duration [s] (cost.md, else the spec estimate) and the seconds estimated."""
    out, estimated = [], 0.0
    for s in states:
        assert s.run_spec is not None
        found = rows.get((s.run_spec.experiment, s.job.configuration))
        out.append(found if found is not None else s.expected.seconds)
        estimated += 0.0 if found is not None else s.expected.seconds
    return out, estimated


def _makespan(queue: Sequence[JobState], cost: dict[str, float], workers: int) -> float:
    index = {s.job.spec_hash: i for i, s in enumerate(queue)}
    waits = [[index[h] for h in s.waits_for if h in index] for s in queue]
    return simulate([cost[s.job.spec_hash] for s in queue], waits, workers).makespan


def experiment_order(specs: Sequence[ExperimentSpec]) -> list[str]:
    """The file's order, each experiment moved after the experiments it takes policies from."""
    names = [s.name for s in specs]
    # a policy_from source is named by its experiment, which keeps its runs under its own name
    needs = {s.name: {c.policy_from.split("/")[0] for c in s.configurations if c.policy_from} for s in specs}
    out: list[str] = []
    while len(out) < len(names):
        out.append(next(n for n in names if n not in out and needs[n] - {n} <= set(out)))
    return out


def simulate_release(seeds: int, workers: int) -> None:
    specs = release_specs(REPO / "experiments.toml", seeds)
    states = plan_sweep(None, specs, SweepOptions(evaluate=True))
    seconds, estimated = durations(states, cost_rows(REPO / "docs/reproduction/cost.md"))
    cost = {s.job.spec_hash: d for s, d in zip(states, seconds, strict=True)}
    today = sum(
        _makespan([s for s in states if s.experiment == name], cost, workers)
        for name in experiment_order(specs)
    )
    spec_pool = _makespan(states, cost, workers)
    longest = _makespan(dispatch_order(states, lambda s: cost[s.job.spec_hash], "longest"), cost, workers)
    index = {s.job.spec_hash: i for i, s in enumerate(states)}
    bound = lower_bound(seconds, [[index[h] for h in s.waits_for if h in index] for s in states], workers)
    total = sum(seconds)
    print(f"{len(states)} jobs of {len(specs)} experiments, {seeds} seeds, {workers} workers (a computation)")
    print(f"job minutes: {total / 60:.1f} ({estimated / 60:.1f} of them from the spec estimate)")
    for label, value in (
        ("today: experiment by experiment, spec order", today),
        ("one pool, spec order, waits for sources", spec_pool),
        ("one pool, longest first, waits for sources", longest),
        ("lower bound", bound),
    ):
        print(f"  {label:<46} {value / 60:8.1f} min  ({value / 3600:.2f} h)")


# =========================================================================== real
SPEC = """
version = 1

[experiments.order4]
description = "sweep order benchmark: 4 jobs of unequal length"
seeds = [0]
env = {{ world = "train", max_episode_steps = 200 }}
evaluation = {{ envs = ["train"], episodes = 5 }}

[experiments.order4.algorithm]
kind = "sac"
actor_hidden = [64, 64]
critic_hidden = [64, 64]
batch_size = 64
learning_starts = 500

[experiments.order4.training]
total_steps = 1000
eval_every = 1000
eval_episodes = 5
checkpoint_every = 1000
milestones = []
{configurations}
"""


def _spec_text(steps: Sequence[int]) -> str:
    configurations = "".join(
        f'\n[[experiments.order4.configurations]]\nname = "c{i}"\n'
        f"training = {{ total_steps = {n}, eval_every = {n}, checkpoint_every = {n} }}\n"
        for i, n in enumerate(steps)
    )
    return SPEC.format(configurations=configurations)


def _sweep_wall(order: str, spec: Path, folder: Path) -> float:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["PRSA_RUNS_DIR"] = str(folder / "runs")
    cmd = [sys.executable, "-m", "prsa_cli.cli.app", "sweep", str(spec), "--order", order, "-j", "2"]
    t0 = time.monotonic()
    done = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, check=False)
    wall = time.monotonic() - t0
    if done.returncode != 0:
        sys.exit(f"{order}: prsa sweep failed:\n{done.stdout}{done.stderr}")
    return wall


def real_sweeps(steps: Sequence[int], repeat: int) -> None:
    with tempfile.TemporaryDirectory(prefix="prsa-sweep-order-") as tmp:
        spec = Path(tmp) / "order4.toml"
        spec.write_text(_spec_text(steps))
        print(f"4 jobs of {', '.join(map(str, steps))} steps (spec order), 2 workers")
        print("| run | order | wall [s] | load average before |")
        print("|---|---|---|---|")
        for i in range(repeat):
            for order in ("spec", "longest") if i % 2 == 0 else ("longest", "spec"):
                load = os.getloadavg()[0]
                folder = Path(tmp) / f"{order}-{i}"
                folder.mkdir()
                wall = _sweep_wall(order, spec, folder)
                print(f"| {i + 1} | {order} | {wall:.1f} | {load:.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="what", required=True)
    sim = sub.add_parser("simulate")
    sim.add_argument("--seeds", type=int, default=5)
    sim.add_argument("--workers", type=int, default=2)
    real = sub.add_parser("real")
    real.add_argument("--steps", default="1000,1000,2000,4000")
    real.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    if args.what == "simulate":
        simulate_release(args.seeds, args.workers)
    else:
        real_sweeps([int(x) for x in args.steps.split(",")], args.repeat)


if __name__ == "__main__":
    main()
