"""``prsa bench env``: steps per second of ``MaplessNavEnv.step``.

Each case runs seeded uniform random actions in one process, ``repeats`` times, and
keeps the run with the least CPU time (on a shared machine the slower runs measure
the neighbours).
Wall-clock and process CPU time are both reported; with other load on the machine
the CPU-time rate is the steadier figure. Only ``env.step`` is timed, not resets.
The same commands are then replayed through the bare ``Simulator.step`` (episodes
cut at a collision or T_max, so nearly the same states): the difference is the env's
own overhead (action mapping, observation, reward, risk, info) per step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

from prsa_cli.env.kinematics import action_to_velocity
from prsa_cli.env.nav_env import MaplessNavEnv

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
    """Throughput of one (world, observation, reward) case; the best of ``repeats`` runs."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    world: str
    observation: str
    reward: str
    steps: int  # per repeat
    repeats: int
    episodes: int  # per repeat
    step_per_s: float  # env.step calls per wall-clock second
    cpu_step_per_s: float  # env.step calls per second of this process's CPU time
    sim_step_per_s: float  # Simulator.step calls per wall-clock second, same commands
    sim_cpu_step_per_s: float  # Simulator.step calls per second of CPU time
    env_overhead_us: float  # [µs] CPU time per step spent outside Simulator.step


class _Clock:
    """Wall-clock and process-CPU seconds of the timed blocks only."""

    def __init__(self) -> None:
        self.wall = 0.0
        self.cpu = 0.0

    def __enter__(self) -> _Clock:
        self._w0 = time.perf_counter()
        self._c0 = time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall += time.perf_counter() - self._w0
        self.cpu += time.process_time() - self._c0


def _time_env(env: MaplessNavEnv, actions: np.ndarray) -> tuple[_Clock, int]:
    step = env.step
    clock = _Clock()
    episodes = 0
    i, n = 0, len(actions)
    while i < n:
        env.reset()
        episodes += 1
        with clock:
            while i < n:
                _, _, terminated, truncated, _ = step(actions[i])
                i += 1
                if terminated or truncated:
                    break
    return clock, episodes


def _time_sim(env: MaplessNavEnv, actions: np.ndarray) -> _Clock:
    sim, robot = env.sim, env.robot
    commands = [
        action_to_velocity(a_v, a_w, robot.v_min, robot.v_max, robot.w_max) for a_v, a_w in actions.tolist()
    ]
    clock = _Clock()
    i, n = 0, len(commands)
    while i < n:
        env.reset()
        k = 0
        with clock:
            while i < n:
                sim.step(*commands[i])
                i += 1
                k += 1
                if sim.collided or k >= env.max_episode_steps:
                    break
    return clock


def bench_case(case: EnvBenchCase, steps: int, repeats: int = 3, seed: int = 0) -> EnvBenchResult:
    """Time ``steps`` env steps of ``case``, ``repeats`` times; keep the fastest run."""
    env = MaplessNavEnv(case.world, case.observation, case.reward, seed=seed)
    rng = np.random.default_rng(seed)
    _time_env(env, rng.uniform(-1.0, 1.0, size=(WARMUP_STEPS, 2)).astype(np.float32))  # compile, warm up
    best: tuple[_Clock, int] | None = None
    best_sim: _Clock | None = None
    for _ in range(repeats):
        actions = rng.uniform(-1.0, 1.0, size=(steps, 2)).astype(np.float32)
        run = _time_env(env, actions)
        sim = _time_sim(env, actions)
        if best is None or run[0].cpu < best[0].cpu:
            best = run
        if best_sim is None or sim.cpu < best_sim.cpu:
            best_sim = sim
    assert best is not None and best_sim is not None
    clock, episodes = best
    env.close()
    return EnvBenchResult(
        world=case.world,
        observation=case.observation,
        reward=case.reward,
        steps=steps,
        repeats=repeats,
        episodes=episodes,
        step_per_s=steps / clock.wall,
        cpu_step_per_s=steps / clock.cpu,
        sim_step_per_s=steps / best_sim.wall,
        sim_cpu_step_per_s=steps / best_sim.cpu,
        env_overhead_us=1e6 * (clock.cpu - best_sim.cpu) / steps,
    )


def bench_env(
    steps: int = 20_000, repeats: int = 3, seed: int = 0, cases: tuple[EnvBenchCase, ...] = CASES
) -> list[EnvBenchResult]:
    """Time every case; see the module docstring."""
    return [bench_case(case, steps, repeats, seed) for case in cases]
