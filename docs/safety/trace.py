"""Step-by-step trace of one shielded episode: where the robot is, what the policy commanded,
what the shield sent, and the deadlock rotation's state. docs/safety.md quotes it for the
stall of guided + shield (s1) on mrpb_maze's task 13.

    python docs/safety/trace.py prsa-s1 maze 13 --envs-of safety --guide --steps 500:580
    python docs/safety/trace.py prsa-s1 denv0@0.4 13 --task-seed 4242 --steps 76:84 --tracks

The task is the scenario's fixed task ``TASK`` (task seed 0), reset as ``prsa eval`` resets it.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    from prsa_cli.agents.policy_file import load_policy_file
    from prsa_cli.evaluation.deployments import deployed
    from prsa_cli.evaluation.episodes import fixed_tasks, load_scenario_world, make_env, parse_envs
    from prsa_cli.experiments.spec import RunSpec, load_experiment
    from prsa_cli.policies import resolve

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("policy")
    parser.add_argument("env", help="one scenario, as prsa eval --envs")
    parser.add_argument("task", type=int, help="index of the fixed task")
    parser.add_argument("--envs-of", metavar="EXP", help="env labels as experiments.toml's EXP has them")
    parser.add_argument("--guide", action="store_true", help="drive to sub-goals on the map's plan")
    parser.add_argument("--steps", default="0:100000", metavar="FROM:TO", help="the steps to print")
    parser.add_argument("--task-seed", type=int, default=0, help="seed of the task list (0: the table's)")
    parser.add_argument(
        "--tracks",
        action="store_true",
        help="also the tracked clusters moving at min_speed or more within 2 m",
    )
    args = parser.parse_args()
    first, _, last = args.steps.partition(":")
    shown = range(int(first), int(last or 100000))
    policy = resolve(args.policy)
    spec = RunSpec.model_validate(policy.run_spec)
    declared = spec.configuration
    if args.envs_of:
        declared = load_experiment(ROOT / "experiments.toml", args.envs_of).configurations[0]
    scenario = parse_envs(args.env, declared, None)[0]
    world = load_scenario_world(scenario)
    env = make_env(spec.configuration, world, seed=0, scenario=scenario)
    driver, _ = deployed(load_policy_file(policy, env), env, True, args.guide)
    inner: Any = driver.policy  # what the shield filters: the policy, or the guided policy
    commanded: list[np.ndarray] = []
    act = inner.act

    def recorded(obs: np.ndarray, e: Any) -> np.ndarray:
        commanded.append(np.asarray(act(obs, e)))
        return commanded[-1]

    inner.act = recorded

    task = fixed_tasks(world, args.task + 1, args.task_seed)[args.task]
    obs, _ = env.reset(seed=args.task_seed + args.task, options={"task": task, "task_id": args.task})
    driver.reset(env)
    shield = driver.shield
    print("step  x [m]  y [m]  yaw [rad]  commanded (a_v, a_w)  sent (a_v, a_w)  stops in a row  rotation")
    for step in range(100000):
        sent = driver.act(obs, env)
        if step in shown:
            x, y, yaw = env.sim.pose
            a_v, a_w = commanded[-1]
            print(
                f"{step:5d} {x:6.2f} {y:6.2f} {yaw:9.2f}   ({a_v:5.2f}, {a_w:5.2f})"
                f"        ({sent[0]:5.2f}, {sent[1]:5.2f})"
                f"   {shield.stops_in_a_row:6d}        {shield.rotation:+.0f}"
                + (f"   {_moving_tracks(shield.tracker, (x, y, yaw))}" if args.tracks else "")
            )
        obs, _, terminated, truncated, info = env.step(sent)
        if terminated or truncated:
            print(f"episode ends at step {step}: {info['outcome']}")
            break


def _moving_tracks(tracker: Any, pose: tuple[float, float, float]) -> str:
    """The tracker's clusters within 2 m moving at ``min_speed`` or more: bearing [°], distance
    [m] and speed [m/s] of each, and its shape (o: a circle, |: a line, ?: neither)."""
    x, y, yaw = pose
    out = []
    for k, (centre, velocity) in enumerate(zip(tracker._centroids, tracker._velocities, strict=True)):
        dx, dy = centre[0] - x, centre[1] - y
        speed = float(np.hypot(*velocity))
        if np.hypot(dx, dy) > 2.0 or speed < tracker.config.min_speed:
            continue
        bearing = (np.degrees(np.arctan2(dy, dx) - yaw) + 180.0) % 360.0 - 180.0
        shape = "o" if tracker._fit_ok[k] else "|" if tracker._straight[k] else "?"
        out.append(f"{bearing:+.0f}° {np.hypot(dx, dy):.2f} m {speed:.2f} m/s {shape}")
    return "; ".join(out)


if __name__ == "__main__":
    main()
