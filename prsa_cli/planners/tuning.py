"""Parameter sweeps of the planners on the ``train`` world only (never the test worlds).

``python -m prsa_cli.planners.tuning apf|movebase [--tasks N] [--world train]``
prints, for every configuration of the grid below, the success / collision /
lost counts over the world's first N evaluation tasks, best first (most successes,
then fewest collisions, then fewest steps). ``docs/planners.md`` records the
result and the defaults chosen from it.
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections.abc import Callable
from typing import Any

from prsa_cli.planners.config import APFConfig, MoveBaseConfig

APF_GRID: dict[str, tuple[Any, ...]] = {
    "k_att": (0.3, 0.6, 1.0),
    "k_rep": (0.01, 0.03, 0.1),
    "rho0": (0.6, 1.0, 1.5),
    "k_w": (1.0, 2.0),
}

MOVEBASE_GRID: dict[str, tuple[Any, ...]] = {
    "global_planner.planner_frequency": (0.0, 1.0),
    "dwa.acc_lim_theta": (3.2, 8.0),
}


def make_config(kind: str, params: dict[str, Any]) -> APFConfig | MoveBaseConfig:
    """The config of ``kind`` with dotted ``params`` ("dwa.sim_time") over the defaults."""
    nested: dict[str, Any] = {"kind": kind}
    for key, value in params.items():
        *sections, name = key.split(".")
        table = nested
        for section in sections:
            table = table.setdefault(section, {})
        table[name] = value
    model = APFConfig if kind == "apf" else MoveBaseConfig
    return model.model_validate(nested)


def sweep(
    kind: str,
    grid: dict[str, tuple[Any, ...]] | None = None,
    world: str = "train",
    n_tasks: int = 50,
    seed: int = 0,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate every configuration of ``grid`` (default: the module's) on ``n_tasks`` tasks of ``world``."""
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.planners import make_planner
    from prsa_cli.planners.rollout import rollout
    from prsa_cli.simulator.tasks import evaluation_tasks

    env = MaplessNavEnv(world, max_episode_steps=500)
    tasks = evaluation_tasks(env.world, n=n_tasks, seed=seed)
    if grid is None:
        grid = APF_GRID if kind == "apf" else MOVEBASE_GRID
    rows = []
    for values in itertools.product(*grid.values()):
        params = dict(zip(grid, values, strict=True))
        policy = make_planner(make_config(kind, params))
        episodes = [rollout(env, policy, task, k) for k, task in enumerate(tasks)]
        counts = {o: sum(e.outcome == o for e in episodes) for o in ("success", "collision", "lost")}
        steps = sum(e.steps for e in episodes if e.outcome == "success") / max(counts["success"], 1)
        rows.append({**params, **counts, "mean_success_steps": round(steps, 1)})
        if on_row is not None:
            on_row(rows[-1])
    rows.sort(key=lambda r: (-r["success"], r["collision"], r["mean_success_steps"]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=["apf", "movebase"])
    parser.add_argument("--world", default="train")
    parser.add_argument("--tasks", type=int, default=50)
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="replace the grid, e.g. dwa.sim_time=1.7,2.5",
    )
    args = parser.parse_args()
    grid = {k: tuple(json.loads(v) for v in vs.split(",")) for k, vs in (g.split("=", 1) for g in args.grid)}

    def show(row: dict[str, Any]) -> None:
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)

    rows = sweep(args.kind, grid or None, args.world, args.tasks, on_row=show)
    print("best first:")
    for row in rows:
        show(row)


if __name__ == "__main__":
    main()
