"""Which sensor model makes the shielded policy hit static geometry: each model of the
``realistic`` level alone (the others off), then all of them, on a scenario's fixed tasks.

    python docs/safety/sensor_ablation.py prsa-s0,prsa-s1,prsa-s2 senv2,denv0@0.0 30 [--level realistic]

A diagnosis for docs/reproduction/robustness.md, not a tuning step: nothing here changes a
value of the shield or of the models. A static hit is a collision episode that ended within
the collision distance + 5 mm of the world's static geometry (docs/safety/make_table.py).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

GROUPS: dict[str, tuple[str, ...]] = {  # each model with the fields it owns
    "range noise": ("range_sigma0", "range_sigma_k"),
    "dropout": ("dropout",),
    "spurious": ("spurious",),
    "bearing jitter": ("angle_sigma_deg",),
    "scan latency": ("scan_latency",),
    "command latency": ("command_latency",),
    "odometry": ("odom_scale", "odom_rot_scale", "odom_heading_walk"),
}


def main() -> None:
    from make_table import STATIC_HIT  # this folder's rule for a collision on static geometry

    from prsa_cli.agents.policy_file import load_policy_file
    from prsa_cli.evaluation.episodes import fixed_tasks, load_scenario_world, make_env, parse_envs
    from prsa_cli.experiments.spec import RunSpec
    from prsa_cli.policies import resolve
    from prsa_cli.safety import ShieldedPolicy, shield_for
    from prsa_cli.simulator.sensors import LEVELS
    from prsa_cli.simulator.tasks import static_distance

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("policies", help="comma-separated shipped policies (prsa policies list)")
    parser.add_argument("envs", help="comma-separated scenarios, as prsa eval --envs (no level)")
    parser.add_argument("episodes", type=int)
    parser.add_argument("--level", default="realistic")
    args = parser.parse_args()
    level = LEVELS[args.level].model_dump()
    models: dict[str, dict[str, Any]] = {"none": {}}
    models |= {name: {k: level[k] for k in fields} for name, fields in GROUPS.items()}
    models["all"] = level
    print(f"| model ({args.level} values) | env | episodes | collisions | static hits |")
    print("|---|---|---|---|---|")
    for env_name in args.envs.split(","):
        for name, fields in models.items():
            episodes = collisions = hits = 0
            for policy_name in args.policies.split(","):
                policy = resolve(policy_name)
                spec = RunSpec.model_validate(policy.run_spec)
                plain = parse_envs(env_name, spec.configuration, None)[0]
                scenario = type(plain).model_validate({**plain.model_dump(), "sensors": fields or None})
                world = load_scenario_world(scenario)
                env = make_env(spec.configuration, world, seed=0, scenario=scenario)
                agent: Any = ShieldedPolicy(load_policy_file(policy, env), shield_for(env))
                for k, task in enumerate(fixed_tasks(world, args.episodes, 0)):
                    obs, _ = env.reset(seed=k, options={"task": task, "task_id": k})
                    agent.reset(env)
                    while True:
                        obs, _, terminated, truncated, info = env.step(agent.act(obs, env))
                        if terminated or truncated:
                            break
                    episodes += 1
                    if info["outcome"] == "collision":
                        collisions += 1
                        near = static_distance(world, np.array([env.sim.pose[:2]]))[0]
                        hits += int(float(near) < STATIC_HIT)
            print(f"| {name} | {env_name} | {episodes} | {collisions} | {hits} |", flush=True)


if __name__ == "__main__":
    main()
