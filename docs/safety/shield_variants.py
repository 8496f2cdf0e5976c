"""Shielded evaluation of a shipped policy with ShieldConfig overrides, outcome counts per world:
how docs/safety.md chose the shield's margins (tuned on the shipped policies' fixed tasks).

    python docs/safety/shield_variants.py prsa-s0 senv2,senv3 20 margin=0.01
    python docs/safety/shield_variants.py prsa-s0 denv0@0.4 20 margin=0.01 moving_margin=0.1
    python docs/safety/shield_variants.py prsa-s0 senv2 20 --no-shield
    python docs/safety/shield_variants.py prsa-s0 S,D1,maze 20 --envs-of safety --guide guide.lookahead=2.0

Episodes are the scenario's fixed tasks (task seed 0, or ``--task-seed``), run as ``prsa eval --model``
runs them.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    from prsa_cli.agents.policy_file import load_policy_file
    from prsa_cli.evaluation.episodes import fixed_tasks, load_scenario_world, make_env, parse_envs, run_tasks
    from prsa_cli.experiments.spec import RunSpec
    from prsa_cli.policies import resolve
    from prsa_cli.safety import ShieldConfig, ShieldedPolicy, shield_for
    from prsa_cli.safety.obstacle_tracking import MovingObstacleTracker, TrackerConfig

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("policy")
    parser.add_argument("envs", help="comma list, as prsa eval --envs")
    parser.add_argument("episodes", type=int)
    parser.add_argument("overrides", nargs="*", help="ShieldConfig field=value, or tracker.FIELD=value")
    parser.add_argument("--no-shield", action="store_true")
    parser.add_argument("--guide", action="store_true", help="drive to sub-goals on the map's plan")
    parser.add_argument(
        "--envs-of", metavar="EXP", help="env labels as experiments.toml's EXP has them (maze: T_max 3000)"
    )
    parser.add_argument("--task-seed", type=int, default=0, help="seed of the task lists (0: the table's)")
    args = parser.parse_intermixed_args()
    pairs = [a.split("=", 1) for a in args.overrides]
    guide_over = {k.removeprefix("guide."): float(v) for k, v in pairs if k.startswith("guide.")}
    pairs = [(k, v) for k, v in pairs if not k.startswith("guide.")]
    over = {k: _typed(ShieldConfig, k, v) for k, v in pairs if not k.startswith("tracker.")}
    tracker_over = {
        k.removeprefix("tracker."): _typed(TrackerConfig, k.removeprefix("tracker."), v)
        for k, v in pairs
        if k.startswith("tracker.")
    }
    policy = resolve(args.policy)
    spec = RunSpec.model_validate(policy.run_spec)
    declared = spec.configuration
    if args.envs_of:
        from prsa_cli.experiments.spec import load_experiment

        declared = load_experiment(ROOT / "experiments.toml", args.envs_of).configurations[0]
    for scenario in parse_envs(args.envs, declared, None):
        world = load_scenario_world(scenario)
        env = make_env(spec.configuration, world, seed=0, scenario=scenario)
        agent: Any = load_policy_file(policy, env)
        if args.guide:
            from prsa_cli.planners.map_guide import GuidedPolicy

            agent = GuidedPolicy(agent, **guide_over)
        if not args.no_shield:
            shield = shield_for(env, ShieldConfig(**over))  # type: ignore[arg-type]
            if tracker_over:
                shield.tracker = MovingObstacleTracker(shield.cos, shield.sin, TrackerConfig(**tracker_over))  # type: ignore[arg-type]
            agent = ShieldedPolicy(agent, shield)
        tasks = fixed_tasks(world, args.episodes, args.task_seed)
        episodes = run_tasks(env, agent, tasks, seed=args.task_seed)
        counts = Counter(e.record.outcome for e in episodes)
        shown = "no shield" if args.no_shield else ({**over, **tracker_over} or "defaults")
        if args.guide:
            shown = f"guided {guide_over or ''}, {shown}"
        print(f"{args.policy} {scenario.label} {shown}: {dict(counts)}", flush=True)


def _typed(config: Any, field: str, value: str) -> float | int:
    """``value`` as the type of ``config``'s default for ``field`` (sample counts are ints)."""
    default = getattr(config(), field)
    return int(value) if isinstance(default, int) else float(value)


if __name__ == "__main__":
    main()
