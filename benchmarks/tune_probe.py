"""Reward/hyper-parameter probe on the `train` world only (never the test worlds).

Trains one configuration with the project's Trainer and prints, every EVAL_EVERY
steps, the success/collision/lost rates of the deterministic policy on the fixed
evaluation tasks of `train`. Used to choose the defaults (docs/ledger.md; logs in docs/tuning/*.jsonl).

    python benchmarks/tune_probe.py --steps 60000 --set reward.kappa1=20 --tag k1-20
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np


def _parse_sets(items: list[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {"reward": {}, "algorithm": {}, "observation": {}, "env": {}}
    for item in items:
        key, value = item.split("=", 1)
        section, field = key.split(".", 1)
        out[section][field] = json.loads(value) if value[:1] in "[{-0123456789tf" else value
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--algo", default="irsac")
    parser.add_argument("--obs", default="prsa")
    parser.add_argument("--reward", default="r1")
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--tag", default="probe")
    parser.add_argument("--out", default="runs/local/tuning")
    args = parser.parse_args()

    import torch
    from gymnasium.spaces import Box

    from prsa_cli.agents.config import config_from_dict
    from prsa_cli.agents.trainer import AgentPolicy, Trainer
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.catalog import load_world
    from prsa_cli.simulator.tasks import evaluation_tasks

    torch.set_num_threads(1)
    sets = _parse_sets(args.set)
    env_kwargs = {"max_episode_steps": 500, **sets["env"]}
    world = load_world("train")
    make: Callable[[], MaplessNavEnv] = lambda: MaplessNavEnv(  # noqa: E731
        world=world,
        observation={"kind": args.obs, **sets["observation"]},
        reward={"kind": args.reward, **sets["reward"]},
        **env_kwargs,
    )
    config = config_from_dict({"kind": args.algo, **sets["algorithm"]})
    trainer = Trainer(make, config, seed=args.seed, total_steps=args.steps)
    eval_env = make()
    tasks = evaluation_tasks(world, n=args.episodes, seed=0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / f"{args.tag}.jsonl"
    t0 = time.perf_counter()
    with log_path.open("w") as log:
        step = 0
        while step < args.steps:
            step = min(step + args.eval_every, args.steps)
            trainer.run(until=step)
            policy = AgentPolicy(trainer.agent, cast(Box, eval_env.action_space))
            outcomes: list[str] = []
            for i, task in enumerate(tasks):
                obs, _ = eval_env.reset(seed=i, options={"task": task})
                while True:
                    obs, _, term, trunc, info = eval_env.step(policy.act(obs))
                    if term or trunc:
                        outcomes.append(str(info["outcome"]))
                        break
            rets = trainer.episode_returns[-50:]
            row = {
                "step": step,
                "elapsed_s": round(time.perf_counter() - t0, 1),
                "SR": outcomes.count("success") / len(tasks),
                "CR": outcomes.count("collision") / len(tasks),
                "LR": outcomes.count("lost") / len(tasks),
                "train_return": float(np.mean(rets)) if rets else float("nan"),
                "episodes": trainer.n_episodes,
            }
            print(json.dumps(row), flush=True)
            log.write(json.dumps(row) + "\n")
            log.flush()


if __name__ == "__main__":
    main()
