"""Training throughput: one env step plus one gradient update per step, batch 256.

Compares this project's SAC, IRSAC and TD3 with Stable-Baselines3's SAC (the peer, from
the optional ``bench`` extra) at the same hidden sizes, on the navigation env
(``prsa/MaplessNav-v0``: PRSA state, R1 reward, the ``train`` world).

Fairness on a shared machine: every agent is built and warmed up first, then the timed
rounds alternate between agents (the order rotates each round), so a load spike from
another process hits all of them alike; each agent's figure is the median of its
rounds. All agents run in this one process with the same torch thread count.

Roofline: the speed of a small-network update is bounded by its matrix products. For
each agent the benchmark counts the floating-point operations of one real gradient
update with ``torch.utils.flop_counter.FlopCounterMode`` (forward and backward matmuls,
batched matmuls and convolutions; the optimizer's element-wise work is not counted) and
measures this machine's best matmul rate at the update's layer shapes. Their quotient is the
fastest the update could run if everything but the matmuls were free: ``floor_steps_per_s``.
Dividing it by SB3's measured rate gives ``max_ratio_vs_sb3``, the best ratio any exact
implementation of the same update could reach here.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

from pydantic import BaseModel

if TYPE_CHECKING:
    from prsa_cli.agents.config import AnyAgentConfig

AGENTS = ("sac", "irsac", "td3", "itd3", "sb3_sac")
TARGETS = {"sac": 2.0, "irsac": 1.5}  # the required rate: at least this many times SB3's SAC


class TrainBenchRow(BaseModel):
    agent: str
    hidden: int
    steps_per_s: float  # median over rounds
    rounds: list[float]
    ratio_vs_sb3: float | None
    target_ratio: float | None
    gflop_per_update: float  # counted matmul work of one gradient update (forward + backward)
    attained_gflop_s: float  # gflop_per_update × steps_per_s
    floor_steps_per_s: float  # matmul peak / gflop_per_update: no exact update can be faster
    max_ratio_vs_sb3: float | None  # floor_steps_per_s / SB3's steps_per_s


class TrainBenchResult(BaseModel):
    env: str
    threads: int
    steps: int
    rounds: int
    batch_size: int
    matmul_peak_gflop_s: dict[int, float]  # per hidden size: best of (256, k) @ (k, k), k ∈ {h, 512}
    load_average_1min_before: float
    load_average_1min_after: float
    results: list[TrainBenchRow]


# The env each agent kind is timed on: the navigation env (PRSA + R1, world ``train``); for
# ``itd3`` the raw 190-beam scan and R3, the reference ITD3-CLN network its speed was measured on
# (Fig. 10 now trains a narrower one over the 38 LN sectors, docs/tuning/itd3-cln.md).
_BENCH_ENVS: dict[str, tuple[dict[str, Any], str]] = {
    "sac": ({}, "prsa/MaplessNav-v0 (world train, prsa, r1)"),
    "itd3": (
        {"observation": {"kind": "raw"}, "reward": {"kind": "r3"}},
        "prsa/MaplessNav-v0 (world train, raw, r3)",
    ),
}


def make_bench_env(kind: str = "sac") -> tuple[Any, str]:
    """The env ``kind`` is timed on (see ``_BENCH_ENVS``) and its label."""
    import gymnasium as gym

    import prsa_cli  # noqa: F401  (registers prsa/MaplessNav-v0)

    kwargs, label = _BENCH_ENVS["itd3" if kind == "itd3" else "sac"]
    return gym.make("prsa/MaplessNav-v0", **kwargs), label


def env_label(agents: Sequence[str]) -> str:
    """The env each agent is timed on: one label, with ``itd3``'s own env named apart."""
    parts = [_BENCH_ENVS["sac"][1]] if any(k != "itd3" for k in agents) else []
    if "itd3" in agents:
        parts.append(f"itd3: {_BENCH_ENVS['itd3'][1]}")
    return "; ".join(parts)


class Runner(NamedTuple):
    timed: Callable[[int], float]  # run N env steps (+1 update each) → steps/s
    gflop: Callable[[], float]  # counted GFLOP of one gradient update


def _count_gflop(fn: Callable[[], object]) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter:
        fn()
    return counter.get_total_flops() / 1e9


def matmul_peak_gflop_s(hidden: int, batch: int = 256, repeats: int = 50) -> float:
    """This machine's best matmul rate over the update's shapes (GFLOP/s).

    Best-of-3 timing of (batch, k) @ (k, k) for k = ``hidden`` and k = 512 (the ICM's
    widest layer), maximised over both, so the floor derived from it is an upper bound.
    """
    import torch

    best_rate = 0.0
    for k in sorted({hidden, 512}):
        a, b = torch.randn(batch, k), torch.randn(k, k)
        for _ in range(5):
            a @ b
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(repeats):
                a @ b
            best = min(best, (time.perf_counter() - t0) / repeats)
        best_rate = max(best_rate, 2.0 * batch * k * k / best / 1e9)
    return best_rate


def bench_agent_config(kind: str, hidden: int, threads: int, warmup: int) -> AnyAgentConfig:
    """The config the bench times: SB3's SAC settings, so each side does equal work per step."""
    from prsa_cli.agents.config import config_from_dict

    itd3 = (
        {"cln": True, "lidar_slice": (0, 190), "n_step": 3, "prioritized": True} if kind == "itd3" else {}
    )  # the reference ITD3-CLN network (CLN 16/32 over the raw scan), kept fixed across versions
    return config_from_dict(
        {
            **itd3,
            "kind": "td3" if kind == "itd3" else kind,
            "actor_hidden": (hidden, hidden),
            "critic_hidden": (hidden, hidden),
            "batch_size": 256,
            "learning_starts": warmup,
            "buffer_size": 100_000,
            "train_every": 1,  # SB3's train_freq = 1: the same update-to-data ratio, so equal work per step
            "threads": threads,
        }
    )


def _ours(kind: str, hidden: int, threads: int, warmup: int, seed: int) -> Runner:
    from prsa_cli.agents.trainer import Trainer

    cfg = bench_agent_config(kind, hidden, threads, warmup)
    env, _ = make_bench_env(kind)
    trainer = Trainer(env, cfg, seed=seed, total_steps=10**9)
    trainer.run(until=warmup + 5)  # fill the buffer, run the first updates

    def timed(steps: int) -> float:
        t0 = time.perf_counter()
        trainer.run(until=trainer.global_step + steps)
        return steps / (time.perf_counter() - t0)

    def gflop() -> float:
        # one real update on a real batch; it moves the networks, as a timed step would
        batch = trainer.buffer.sample(cfg.batch_size)
        return _count_gflop(lambda: trainer.agent.update(batch, trainer.n_updates))

    return Runner(timed, gflop)


def _sb3(hidden: int, warmup: int, seed: int) -> Runner:
    from stable_baselines3 import SAC

    env, _ = make_bench_env()
    model = SAC(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [hidden, hidden]},
        batch_size=256,
        learning_starts=warmup,
        buffer_size=100_000,
        train_freq=1,
        gradient_steps=1,
        device="cpu",
        seed=seed,
        verbose=0,
    )
    model.learn(total_timesteps=warmup + 5)

    def timed(steps: int) -> float:
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps, reset_num_timesteps=False)
        return steps / (time.perf_counter() - t0)

    def gflop() -> float:
        return _count_gflop(lambda: model.train(gradient_steps=1, batch_size=256))

    return Runner(timed, gflop)


def sb3_available() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def bench_train(
    hidden_sizes: Sequence[int] = (256, 512),
    steps: int = 200,
    rounds: int = 3,
    threads: int | None = None,
    agents: Sequence[str] = AGENTS,
    warmup: int = 300,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> TrainBenchResult:
    """Steps/s of each agent at each hidden size (see the module docstring)."""
    import torch

    unknown = set(agents) - set(AGENTS)
    if unknown:
        raise ValueError(f"unknown agents {sorted(unknown)}; choose from {list(AGENTS)}")
    n_threads = threads or max(1, torch.get_num_threads())
    torch.set_num_threads(n_threads)
    load_before = os.getloadavg()[0]
    env_name = env_label(agents)
    rows: list[TrainBenchRow] = []
    peaks: dict[int, float] = {}
    for hidden in hidden_sizes:
        runners = _runners(agents, hidden, n_threads, warmup, seed)
        measured = _timed_rounds(runners, hidden, rounds, steps, progress)
        peak = peaks[hidden] = round(matmul_peak_gflop_s(hidden), 2)
        rows += _rows(runners, measured, hidden, peak)
    return TrainBenchResult(
        env=env_name,
        threads=n_threads,
        steps=steps,
        rounds=rounds,
        batch_size=256,
        matmul_peak_gflop_s=peaks,
        load_average_1min_before=round(load_before, 2),
        load_average_1min_after=round(os.getloadavg()[0], 2),
        results=rows,
    )


def _runners(agents: Sequence[str], hidden: int, threads: int, warmup: int, seed: int) -> dict[str, Runner]:
    """Each agent built and warmed up (its buffer filled, its first updates taken)."""
    import torch

    runners: dict[str, Runner] = {}
    for kind in agents:
        if kind == "sb3_sac":
            runners[kind] = _sb3(hidden, warmup, seed)
            torch.set_num_threads(threads)  # SB3 may touch the setting
        else:
            runners[kind] = _ours(kind, hidden, threads, warmup, seed)
    return runners


def _timed_rounds(
    runners: dict[str, Runner], hidden: int, rounds: int, steps: int, progress: Callable[[str], None] | None
) -> dict[str, list[float]]:
    """Steps/s of each agent per round; the order of the agents rotates from round to round."""
    measured: dict[str, list[float]] = {k: [] for k in runners}
    names = list(runners)
    for r in range(rounds):
        for kind in names[r % len(names) :] + names[: r % len(names)]:
            measured[kind].append(runners[kind].timed(steps))
            if progress is not None:
                progress(f"hidden {hidden} round {r + 1}/{rounds}: {kind} {measured[kind][-1]:.1f} steps/s")
    return measured


def _rows(
    runners: dict[str, Runner], measured: dict[str, list[float]], hidden: int, peak: float
) -> list[TrainBenchRow]:
    """One row per agent: the median rate, its ratio to SB3's, and the roofline figures."""
    medians = {k: statistics.median(v) for k, v in measured.items()}
    sb3 = medians.get("sb3_sac")
    rows: list[TrainBenchRow] = []
    for kind, runner in runners.items():
        work = runner.gflop()
        floor = peak / work
        rows.append(
            TrainBenchRow(
                agent=kind,
                hidden=hidden,
                steps_per_s=round(medians[kind], 2),
                rounds=[round(x, 2) for x in measured[kind]],
                ratio_vs_sb3=None if sb3 is None else round(medians[kind] / sb3, 3),
                target_ratio=TARGETS.get(kind),
                gflop_per_update=_significant(work),
                attained_gflop_s=_significant(work * medians[kind]),
                floor_steps_per_s=_significant(floor),
                max_ratio_vs_sb3=None if sb3 is None else round(floor / sb3, 3),
            )
        )
    return rows


def _significant(x: float, digits: int = 4) -> float:
    """``x`` to ``digits`` significant digits. Fixed decimals lose the small values of tiny sizes
    (hidden 16 on a loaded machine): an attained 0.25 GFLOP/s to two decimals is up to 2 % off
    the product of the columns it comes from."""
    return float(f"{x:.{digits}g}")
