"""MoveBase's failures by kind on the worlds of an experiment, through the evaluation pipeline.

``python -m prsa_cli.planners.survey [--exp safety-movebase] [--envs office02,room02] [--json FILE]``
runs the experiment's ``movebase`` configuration (its planner settings, task lists, T_max) on
each env exactly as ``prsa eval`` does (:func:`prsa_cli.evaluation.episodes.run_scenario`), with
no MLflow, and prints per env the SR and the failures by kind (time-out, give-up, collision,
oscillation). With ``--config FILE`` (a TOML planner table) it runs those settings instead.

A reporting tool: the shared maps and test worlds are for reporting only; tuning uses
:mod:`prsa_cli.planners.tuning` on ``train`` and generated worlds.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

FAILURE_KINDS: tuple[str, ...] = ("time-out", "give-up", "collision", "oscillation")


def survey_env(spec: Any, label: str, cfg: Any | None = None) -> dict[str, Any]:
    """Run the ``movebase`` configuration of ``spec`` on its scenario ``label``; one summary dict."""
    from prsa_cli.evaluation.episodes import load_scenario_world, make_env, run_scenario
    from prsa_cli.planners import make_planner

    config = next(c for c in spec.configurations if c.name == "movebase")
    scenario = next(s for s in config.evaluation.envs if s.label == label)
    world = load_scenario_world(scenario)
    task_seed = config.evaluation.task_seed
    env = make_env(config, world, seed=task_seed, scenario=scenario)
    policy = make_planner(cfg if cfg is not None else config.planner)
    t0 = time.perf_counter()
    episodes = run_scenario(
        env, policy, scenario, world, episodes=config.evaluation.episodes, task_seed=task_seed
    )
    env.close()
    kinds: list[str | None] = [e.record.failure for e in episodes]
    failed = [e for e in episodes if e.record.failure is not None]
    reachable = [static_reachable(policy, e.record) for e in failed]
    return {
        "env": label,
        "episodes": len(episodes),
        "sr": sum(e.record.outcome == "success" for e in episodes) / len(episodes),
        "failures": {k: kinds.count(k) for k in FAILURE_KINDS},
        # give-ups (for any trigger) on a task whose static map has a path from start to goal
        "gave_up_with_static_path": sum(
            ok and e.record.failure in ("give-up", "oscillation")
            for e, ok in zip(failed, reachable, strict=True)
        ),
        "wall_s": round(time.perf_counter() - t0, 1),
        "tasks": [
            {
                "task_id": e.record.task_id,
                "failure": e.record.failure,
                "static_path": ok,
                "note": e.note,
                "path_length": round(e.record.path_length, 3),
            }
            for e, ok in zip(failed, reachable, strict=True)
        ],
    }


def static_reachable(policy: Any, record: Any) -> bool:
    """Whether the static map (MoveBase's own static costmap) has a path from the task's start to its goal."""
    from prsa_cli.planners.global_planner import plan

    stack = policy.stack
    start, goal = (record.start_x, record.start_y), (record.goal_x, record.goal_y)
    return bool(plan(stack.static_costmap, start, goal, stack.cfg.global_planner).ok)


def markdown(rows: list[dict[str, Any]]) -> str:
    """The summaries as a Markdown table: SR and failures by kind per env."""
    head = "| env | episodes | SR % | " + " | ".join(FAILURE_KINDS) + " | gave up with a static path |"
    lines = [head, "|---|---:|---:|" + "---:|" * 5]
    for r in rows:
        kinds = " | ".join(str(r["failures"][k]) for k in FAILURE_KINDS)
        static = r.get("gave_up_with_static_path", "-")
        lines.append(f"| {r['env']} | {r['episodes']} | {100 * r['sr']:.0f} | {kinds} | {static} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    from prsa_cli.experiments.spec import load_experiment

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--spec", default="experiments.toml")
    parser.add_argument("--exp", default="safety-movebase")
    parser.add_argument("--envs", default="office02,narrow_graph,maze,room02,tb3_sandbox,S,D1,D2")
    parser.add_argument("--config", type=Path, default=None, help="TOML planner table to run instead")
    parser.add_argument("--json", type=Path, default=None, help="write the summaries here")
    parser.add_argument("--render", type=Path, default=None, help="print a --json file as Markdown")
    args = parser.parse_args(argv)
    if args.render is not None:
        print(markdown(json.loads(args.render.read_text())), end="")
        return
    spec = load_experiment(args.spec, args.exp)
    cfg = None
    if args.config is not None:
        import tomllib

        from prsa_cli.planners.config import parse_planner_config

        cfg = parse_planner_config(tomllib.loads(args.config.read_text()), args.config)
    rows = []
    for label in [t.strip() for t in args.envs.split(",") if t.strip()]:
        row = survey_env(spec, label, cfg)
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "tasks"}), flush=True)
        if args.json is not None:
            args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
