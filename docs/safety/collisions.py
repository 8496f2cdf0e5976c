"""Where a shielded policy collides in a dynamic world: for each collision, the robot's speed,
the hitting obstacle's bearing in the robot frame, its closing speed, and how many steps ago
it was last inside the LiDAR's field (190°). docs/safety.md quotes it for denv0 D2.

    python docs/safety/collisions.py prsa-s2 denv0@0.4 20 [--no-shield] [--task-seed 4242]

Episodes are the scenario's fixed tasks (task seed 0, or ``--task-seed``), reset as ``prsa eval``
resets them.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from typing import Any

import numpy as np


def main() -> None:
    from prsa_cli.agents.policy_file import load_policy_file
    from prsa_cli.evaluation.episodes import fixed_tasks, load_scenario_world, make_env, parse_envs
    from prsa_cli.experiments.spec import RunSpec
    from prsa_cli.policies import resolve
    from prsa_cli.safety import ShieldedPolicy, shield_for
    from prsa_cli.simulator.tasks import static_distance

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("policy")
    parser.add_argument("env", help="one scenario, as prsa eval --envs (a dynamic world)")
    parser.add_argument("episodes", type=int)
    parser.add_argument("--no-shield", action="store_true")
    parser.add_argument("--task-seed", type=int, default=0, help="seed of the task list (0: the table's)")
    args = parser.parse_args()
    policy = resolve(args.policy)
    spec = RunSpec.model_validate(policy.run_spec)
    scenario = parse_envs(args.env, spec.configuration, None)[0]
    world = load_scenario_world(scenario)
    env = make_env(spec.configuration, world, seed=0, scenario=scenario)
    agent: Any = load_policy_file(policy, env)
    if not args.no_shield:
        agent = ShieldedPolicy(agent, shield_for(env))
    half_fov = math.radians(env.lidar.fov_deg / 2.0)
    outcomes: Counter[str] = Counter()
    for k, task in enumerate(fixed_tasks(world, args.episodes, args.task_seed)):
        obs, _ = env.reset(seed=args.task_seed + k, options={"task": task, "task_id": k})
        agent.reset(env)
        bearings: list[np.ndarray] = []  # per step: each moving obstacle's bearing [rad], robot frame
        while True:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, env))
            sim = env.sim
            x, y, theta = sim.pose
            rel = sim.dynamic_positions - (x, y)
            bearings.append((np.arctan2(rel[:, 1], rel[:, 0]) - theta + np.pi) % (2 * np.pi) - np.pi)
            if terminated or truncated:
                break
        outcomes[info["outcome"]] += 1
        if info["outcome"] != "collision":
            continue
        if not len(sim.dynamic_positions):
            print(
                f"task {k:3d}: static world, static geometry "
                f"{float(static_distance(world, np.array([sim.pose[:2]]))[0]):.3f} m away"
            )
            continue
        distance = np.hypot(rel[:, 0], rel[:, 1])
        j = int(np.argmin(distance))
        closing = float(sim.dynamic_velocities[j] @ (-rel[j]) / max(float(distance[j]), 1e-9))
        last_seen = next((i for i, b in enumerate(reversed(bearings)) if abs(b[j]) <= half_fov), None)
        seen = "never seen" if last_seen is None else f"last in the field {last_seen} steps before"
        wall = float(static_distance(world, np.array([[x, y]]))[0])
        print(
            f"task {k:3d}: v {sim.v:.2f} m/s, obstacle at {math.degrees(bearings[-1][j]):+6.1f}°, "
            f"{float(distance[j]):.2f} m centre to centre, closing at {closing:.2f} m/s, {seen}; "
            f"static geometry {wall:.3f} m away"
        )
    print(f"{args.policy} {scenario.label} {'no shield' if args.no_shield else 'shield'}: {dict(outcomes)}")


if __name__ == "__main__":
    main()
