"""``prsa bench env``: steps per second of ``MaplessNavEnv.step``.

Each case runs seeded uniform random actions in one process. Only ``env.step`` is
timed (resets are not); the same commands are then replayed through the bare
``Simulator.step`` (episodes cut at a collision or T_max, so nearly the same
states) so the env's own overhead (action mapping, observation, reward, risk, info)
can be read off as the difference in microseconds per step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

WARMUP_STEPS = 300  # compiles the numba kernels and warms the caches before timing


@dataclass(frozen=True)
class EnvBenchCase:
    world: str
    observation: str
    reward: str


CASES: tuple[EnvBenchCase, ...] = (
    EnvBenchCase("senv2", "prsa", "r1"),
    EnvBenchCase("denv0", "prsa", "r1"),
    EnvBenchCase("senv2", "raw", "r3"),
)


class EnvBenchResult(BaseModel):
    """Throughput of one (world, observation, reward) case."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    world: str
    observation: str
    reward: str
    steps: int
    episodes: int
    step_per_s: float  # env.step calls per second
    us_per_step: float  # [µs] per env.step
    sim_step_per_s: float  # Simulator.step calls per second on the same commands
    env_overhead_us: float  # [µs] per step spent outside Simulator.step


def _time_env(case: EnvBenchCase, actions: np.ndarray, seed: int) -> tuple[float, int]:
    from prsa_cli.env.nav_env import MaplessNavEnv

    env = MaplessNavEnv(case.world, case.observation, case.reward, seed=seed)
    step = env.step
    for warm in range(2):
        n = len(actions) if warm else min(WARMUP_STEPS, len(actions))
        elapsed = 0.0
        episodes = 0
        i = 0
        while i < n:
            env.reset()
            episodes += 1
            t0 = time.perf_counter()
            while i < n:
                _, _, terminated, truncated, _ = step(actions[i])
                i += 1
                if terminated or truncated:
                    break
            elapsed += time.perf_counter() - t0
    env.close()
    return elapsed, episodes


def _time_sim(case: EnvBenchCase, actions: np.ndarray, seed: int) -> float:
    from prsa_cli.env.kinematics import action_to_velocity
    from prsa_cli.env.nav_env import MaplessNavEnv

    env = MaplessNavEnv(case.world, case.observation, case.reward, seed=seed)
    sim, robot = env.sim, env.robot
    commands = [
        action_to_velocity(float(a[0]), float(a[1]), robot.v_min, robot.v_max, robot.w_max) for a in actions
    ]
    elapsed = 0.0
    i = 0
    n = len(commands)
    while i < n:
        env.reset()
        t0 = time.perf_counter()
        k = 0
        while i < n:
            sim.step(*commands[i])
            i += 1
            k += 1
            if sim.collided or k >= env.max_episode_steps:
                break
        elapsed += time.perf_counter() - t0
    return elapsed


def bench_env(
    steps: int = 20_000, seed: int = 0, cases: tuple[EnvBenchCase, ...] = CASES
) -> list[EnvBenchResult]:
    """Time ``steps`` env steps of each case; see the module docstring."""
    results = []
    for case in cases:
        actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, 2)).astype(np.float32)
        env_s, episodes = _time_env(case, actions, seed)
        sim_s = _time_sim(case, actions, seed)
        results.append(
            EnvBenchResult(
                world=case.world,
                observation=case.observation,
                reward=case.reward,
                steps=steps,
                episodes=episodes,
                step_per_s=steps / env_s,
                us_per_step=1e6 * env_s / steps,
                sim_step_per_s=steps / sim_s,
                env_overhead_us=1e6 * (env_s - sim_s) / steps,
            )
        )
    return results
