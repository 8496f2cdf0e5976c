"""Time to a trained policy: this project's agents and their peers, side by side.

Every agent trains on the same env (the ``table4``/``prsa`` configuration of the spec
file: world ``train``, PRSA state, R1 reward, T_max 500), one process per core and one
thread per process (torch, or JAX/XLA for SBX), with the same update frequency (one
gradient update every ``train_every`` env steps, taken from our resolved spec). Every
``eval_every`` env steps the deterministic policy runs the fixed evaluation tasks of
``train`` (task seed 0, 100 by default); the clock stops while it does, so the reported
minutes are training time only.

The agents:

* ``irsac``, ``sac``, ``itd3``: this project's, each with its configuration of the spec
  (``table4/prsa``, ``table3/sac-r1``, ``fig10/itd3-cln``; ``itd3`` sees the 38 LN sectors
  and the R3 reward, as ITD3-CLN does in Fig. 10);
* ``sb3_sac``: Stable-Baselines3's SAC with its own defaults (256×2, batch 256, lr 3e-4);
* ``sbx_sac``: SBX's SAC (Stable-Baselines in JAX) with its own defaults;
* ``sb3_sac_matched``, ``sbx_sac_matched``: the same two with our ``sac``'s hyperparameters,
  read from the configuration our ``sac`` trains with (``--set`` included), on its env
  (:func:`matched_kwargs`; what a peer has no argument for is listed in its settings).

For each (agent, seed) the result holds the env steps and training minutes at which the
success rate first reached 0.8 and 0.9, and the final success rate; per agent, the median
and the worst seed's minutes to 0.9, and the ratios to the peers, each labelled with the
peer's settings (its defaults, or ours matched) (:mod:`prsa_cli.bench.learn_summary`); and
the constructor arguments each peer was given.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Protocol

from pydantic import BaseModel, Field

from prsa_cli.bench.learn_peers import (
    MATCHED_TO,
    PEERS,
    PeerSettings,
    matched_kwargs,
)
from prsa_cli.bench.learn_summary import (
    THRESHOLDS,
    AgentSummary,
    EvalPoint,
    LearnRun,
    PeerRatio,
    first_crossing,
    summarize,
)
from prsa_cli.tracking.provenance import cpu_model, git_state

OURS: dict[str, tuple[str, str]] = {
    "irsac": ("table4", "prsa"),
    "sac": ("table3", "sac-r1"),
    "itd3": ("fig10", "itd3-cln"),
}


AGENTS: tuple[str, ...] = (*OURS, *PEERS)
DEFAULT_AGENTS: tuple[str, ...] = ("irsac", "sac", *PEERS)
PEER_ENV = OURS["irsac"]  # the peers with their defaults train on the paper's configuration's env
SMOKE = {"steps": 600, "eval_every": 300, "eval_episodes": 3, "learning_starts": 200}


class LearnJob(BaseModel):
    """One (agent, seed) training run of the benchmark."""

    agent: str
    seed: int = Field(ge=0)
    steps: int = Field(gt=0)
    eval_every: int = Field(gt=0)
    eval_episodes: int = Field(gt=0)
    spec_path: str
    overrides: list[str] = Field(default_factory=list)  # --set KEY=VALUE for our agents
    train_every: int = Field(gt=0)  # the peers' train_freq: the same update frequency as ours
    learning_starts: int | None = None  # None: each agent's own default


class LearnBenchResult(BaseModel):
    env: str
    spec: str
    overrides: list[str] = Field(default_factory=list)  # --set KEY=VALUE our agents trained with
    steps: dict[str, int]
    eval_every: int
    eval_episodes: int
    train_every: int
    jobs: int
    threads_per_job: int
    cpu_count: int | None
    cpu_model: str | None = None  # absent from results written before it was recorded
    commit: str | None = None
    load_average_1min_before: float
    load_average_1min_after: float
    wall_minutes: float
    peer_settings: dict[str, PeerSettings] = Field(default_factory=dict)  # absent before the matched peers
    runs: list[LearnRun]
    summaries: list[AgentSummary]
    ratios: list[PeerRatio]


# ---- the learners: one interface over our Trainer and the SB3-family models ---------------


class Learner(Protocol):
    def train_until(self, step: int) -> None: ...

    def act(self, obs: Any) -> Any: ...


class OurLearner:
    def __init__(self, config: Any, seed: int, steps: int) -> None:
        from prsa_cli.agents.trainer import AgentPolicy, Trainer
        from prsa_cli.evaluation.episodes import make_env
        from prsa_cli.simulator.catalog import load_world

        env = make_env(config, load_world(config.env.world.ref), seed=seed)
        self.trainer = Trainer(env, config.algorithm, seed=seed, total_steps=steps)
        self.policy = AgentPolicy(self.trainer.agent, env.action_space)  # type: ignore[arg-type]

    def train_until(self, step: int) -> None:
        self.trainer.run(until=step)

    def act(self, obs: Any) -> Any:
        return self.policy.act(obs)


class _PeerLearner:
    """SB3's or SBX's SAC: same class API (SBX subclasses SB3's off-policy algorithm)."""

    def __init__(self, job: LearnJob, config: Any) -> None:
        import importlib

        from prsa_cli.evaluation.episodes import make_env
        from prsa_cli.simulator.catalog import load_world

        sac = importlib.import_module(PEERS[job.agent].library.package).SAC
        env = make_env(config, load_world(config.env.world.ref), seed=job.seed)
        kwargs = peer_settings(job).arguments  # device "cpu": SB3's torch; SBX runs on JAX (pinned to CPU)
        self.model = sac("MlpPolicy", env, seed=job.seed, verbose=0, device="cpu", **kwargs)
        self.done = 0

    def train_until(self, step: int) -> None:
        self.model.learn(total_timesteps=step - self.done, reset_num_timesteps=self.done == 0)
        self.done = step

    def act(self, obs: Any) -> Any:
        return self.model.predict(obs, deterministic=True)[0]


# ---- one job, in its own process ----------------------------------------------------------


def pin_one_thread() -> None:
    """One compute thread for torch and for XLA (set before JAX is imported)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
    os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    os.environ["JAX_PLATFORMS"] = "cpu"
    import torch

    torch.set_num_threads(1)


def _source(agent: str) -> tuple[str, str, bool]:
    """Where ``agent``'s configuration comes from: (experiment, configuration, whether the
    job's ``--set`` overrides and ``learning_starts`` apply to it)."""
    if agent in OURS:
        return (*OURS[agent], True)
    if PEERS[agent].settings == "matched":
        return (*OURS[MATCHED_TO], True)
    return (*PEER_ENV, False)


def takes_overrides(agent: str) -> bool:
    """Whether ``--set`` changes ``agent``: ours, and the matched peers (they copy ``MATCHED_TO``)."""
    return _source(agent)[2]


def _configuration(job: LearnJob, exp: str, name: str, ours: bool) -> Any:
    from prsa_cli.experiments.spec import load_experiment

    overrides = list(job.overrides) if ours else []
    if ours and job.learning_starts is not None:
        overrides.append(f"algorithm.learning_starts={job.learning_starts}")
    spec = load_experiment(job.spec_path, exp, overrides=overrides, seeds=[job.seed], configurations=[name])
    return spec.runs()[0].configuration


def our_trainer(agent: str, steps: int, seed: int = 0, spec_path: str = "experiments.toml") -> Any:
    """The ``Trainer`` this benchmark trains ``agent`` (one of ``OURS``) with, for scripts that
    time its training on their own (``benchmarks/train_cpu.py``, ``compile_update.py``)."""
    job = LearnJob(
        agent=agent, seed=seed, steps=steps, eval_every=steps, eval_episodes=1,
        spec_path=spec_path, train_every=2,
    )  # fmt: skip
    return OurLearner(_configuration(job, *OURS[agent], ours=True), seed, steps).trainer


def peer_settings(job: LearnJob) -> PeerSettings:
    """What the peer ``job.agent`` is given: with its defaults, our update frequency (and the
    job's ``learning_starts``, if set); matched, :func:`matched_kwargs` of ``MATCHED_TO``'s
    configuration as this job resolves it."""
    from prsa_cli.agents.config import SACConfig

    peer = PEERS[job.agent]
    if peer.settings == "defaults":
        given: dict[str, Any] = {"train_freq": job.train_every, "gradient_steps": 1}
        if job.learning_starts is not None:
            given["learning_starts"] = job.learning_starts
        return PeerSettings(arguments=given)
    algorithm = _configuration(job, *_source(job.agent)).algorithm
    if not isinstance(algorithm, SACConfig):
        raise TypeError(f"the matched peers copy a SAC configuration; {MATCHED_TO}'s is {algorithm.kind}")
    kwargs, unmatched = matched_kwargs(algorithm, peer.library)
    return PeerSettings(arguments=kwargs, unmatched=unmatched)


def env_label(jobs: Sequence[LearnJob]) -> str:
    """What the runs train on, read from each chosen agent's resolved configuration (the
    peers with their defaults train on irsac's, without the overrides; the matched peers on
    ``MATCHED_TO``'s)."""
    labels: dict[str, str] = {}
    for job in jobs:
        group = {"defaults": "peers", "matched": "matched peers"}
        key = job.agent if job.agent in OURS else group[PEERS[job.agent].settings]
        if key not in labels:
            c = _configuration(job, *_source(job.agent))
            labels[key] = (
                f"{key}: world {c.env.world.ref}, {c.observation.kind}, {c.reward.kind}, "
                f"T_max {c.env.max_episode_steps}"
            )
    return "prsa/MaplessNav-v0 (" + "; ".join(labels.values()) + ")"


class _LearnerPolicy:
    """A learner as a ``NavigationPolicy`` (what ``run_tasks`` drives): memoryless."""

    def __init__(self, learner: Learner) -> None:
        self.learner = learner

    def reset(self, env: Any = None) -> None:
        """Learned policies keep no state between episodes."""

    def act(self, obs: Any, env: Any = None) -> Any:
        return self.learner.act(obs)


def evaluate(learner: Learner, env: Any, tasks: Sequence[Any]) -> tuple[float, float, float]:
    """(SR, CR, LR) of the deterministic policy on the fixed tasks, through the project's one
    evaluation path (:func:`prsa_cli.evaluation.episodes.run_tasks`)."""
    from prsa_cli.evaluation.episodes import run_tasks

    outcomes = [e.record.outcome for e in run_tasks(env, _LearnerPolicy(learner), tasks, trajectories=False)]
    n = max(len(outcomes), 1)
    return outcomes.count("success") / n, outcomes.count("collision") / n, outcomes.count("lost") / n


def learning_curve(
    learner: Learner,
    eval_env: Any,
    tasks: Sequence[Any],
    *,
    steps: int,
    eval_every: int,
    on_point: Callable[[EvalPoint], None] | None = None,
) -> tuple[list[EvalPoint], float, float]:
    """Train ``learner`` to ``steps``, evaluating it on ``tasks`` every ``eval_every`` env steps with
    the clock stopped: the curve, the training seconds and the evaluation seconds."""
    points: list[EvalPoint] = []
    train_s = eval_s = 0.0
    step = 0
    while step < steps:
        step = min(step + eval_every, steps)
        t0 = time.perf_counter()
        learner.train_until(step)
        t1 = time.perf_counter()
        sr, cr, lr = evaluate(learner, eval_env, tasks)
        train_s += t1 - t0
        eval_s += time.perf_counter() - t1
        points.append(EvalPoint(step=step, train_s=round(train_s, 2), sr=sr, cr=cr, lr=lr))
        if on_point is not None:
            on_point(points[-1])
    return points, train_s, eval_s


def make_learner(job: LearnJob) -> tuple[Learner, Any]:
    """The learner ``job`` trains, and the resolved configuration whose env it trains on."""
    config = _configuration(job, *_source(job.agent))
    if job.agent in OURS:
        return OurLearner(config, job.seed, job.steps), config
    return _PeerLearner(job, config), config


def run_job(job: LearnJob, report: Callable[[str], None] | None = None) -> LearnRun:
    """Train one agent to ``job.steps``, evaluating every ``job.eval_every`` steps."""
    pin_one_thread()
    from prsa_cli.evaluation.episodes import fixed_tasks, make_env
    from prsa_cli.simulator.catalog import load_world

    learner, config = make_learner(job)
    world = load_world(config.env.world.ref)
    eval_env = make_env(config, world, seed=0)
    tasks = fixed_tasks(world, job.eval_episodes, 0)

    def said(p: EvalPoint) -> None:
        if report is not None:
            who, minutes = f"{job.agent} seed {job.seed}", p.train_s / 60
            report(f"{who}: {p.step:,} steps, SR {p.sr:.2f}, {minutes:.2f} min training")

    points, train_s, eval_s = learning_curve(
        learner, eval_env, tasks, steps=job.steps, eval_every=job.eval_every, on_point=said
    )
    steps_to: dict[str, int | None] = {}
    minutes_to: dict[str, float | None] = {}
    for threshold in THRESHOLDS:
        hit = first_crossing(points, threshold)
        steps_to[f"{threshold:.1f}"] = None if hit is None else hit.step
        minutes_to[f"{threshold:.1f}"] = None if hit is None else round(hit.train_s / 60, 3)
    return LearnRun(
        agent=job.agent,
        seed=job.seed,
        steps=job.steps,
        points=points,
        steps_to=steps_to,
        minutes_to=minutes_to,
        final_sr=points[-1].sr,
        train_minutes=round(train_s / 60, 3),
        eval_seconds=round(eval_s, 1),
    )


_REPORTS: Any = None  # the driver's progress queue, inherited by each worker at start-up


def init_worker(reports: Any, driver_pid: int) -> None:
    """Worker start-up: keep the progress queue, and on Linux ask for a SIGTERM when the
    driver dies (even by SIGKILL), so a stopped benchmark leaves no training behind. A
    driver that died before the request was made (the worker was still importing) is
    caught by the parent check right after it."""
    import ctypes
    import signal
    import sys

    global _REPORTS
    _REPORTS = reports
    if sys.platform.startswith("linux"):
        pr_set_pdeathsig = 1
        ctypes.CDLL(None).prctl(pr_set_pdeathsig, signal.SIGTERM)
    if os.getppid() != driver_pid:
        os._exit(1)


def _run_job_reporting(job: LearnJob) -> LearnRun:
    return run_job(job, report=_REPORTS.put)


# ---- the driver --------------------------------------------------------------------------


def missing_peers(agents: Sequence[str]) -> list[str]:
    """The peer packages among ``agents`` that are not installed."""
    import importlib.util

    packages = dict.fromkeys(PEERS[a].library.package for a in agents if a in PEERS)
    return [p for p in packages if importlib.util.find_spec(p) is None]


def plan_jobs(
    agents: Sequence[str],
    seeds: Sequence[int],
    *,
    steps: int,
    peer_steps: int,
    eval_every: int,
    eval_episodes: int,
    spec_path: str | Path,
    overrides: Sequence[str] = (),
    learning_starts: int | None = None,
) -> list[LearnJob]:
    """One job per (seed, agent), seed-major, so agents and peers run side by side.

    ``overrides`` apply to our agents and the matched peers only; each is resolved against
    every configuration they train with first (an ``algorithm`` key of TD3 is no key of
    SAC's), so a bad one fails here, before any training. The default peers' update frequency
    is our first chosen agent's (with the overrides; ``MATCHED_TO``'s if only matched peers
    are ours to configure), or the paper's configuration's when only default peers run (then
    without any); a matched peer's is ``MATCHED_TO``'s.
    """
    from prsa_cli.experiments.spec import load_experiment

    configured = [a for a in agents if a in OURS]
    if MATCHED_TO not in configured and any(a in PEERS and takes_overrides(a) for a in agents):
        configured.append(MATCHED_TO)  # a matched peer trains with its configuration
    resolved = [(OURS[agent], list(overrides)) for agent in configured] or [(OURS["irsac"], [])]
    specs = [  # resolving each validates the overrides against that agent's own configuration
        load_experiment(spec_path, exp, overrides=sets, seeds=[seeds[0]], configurations=[name])
        for (exp, name), sets in resolved
    ]
    every = [int(s.runs()[0].configuration.algorithm.train_every) for s in specs]  # type: ignore[union-attr]
    matched_every = every[configured.index(MATCHED_TO)] if MATCHED_TO in configured else every[0]
    return [
        LearnJob(
            agent=agent,
            seed=seed,
            steps=steps if agent in OURS else peer_steps,
            eval_every=eval_every,
            eval_episodes=eval_episodes,
            spec_path=str(spec_path),
            overrides=list(overrides),
            train_every=matched_every if agent in PEERS and takes_overrides(agent) else every[0],
            learning_starts=learning_starts,
        )
        for seed in seeds
        for agent in agents
    ]


def drain_reports(reports: Any, progress: Callable[[str], None] | None) -> None:
    import queue

    while True:
        try:
            line = reports.get_nowait()
        except queue.Empty:
            return
        if progress is not None:
            progress(line)


def bench_learn(
    jobs_to_run: Sequence[LearnJob], *, jobs: int = 2, progress: Callable[[str], None] | None = None
) -> LearnBenchResult:
    """Run the jobs, ``jobs`` processes at a time (spawned, one thread each)."""
    import multiprocessing as mp

    if not jobs_to_run:
        raise ValueError("no jobs to run")
    settings: dict[str, PeerSettings] = {}  # resolved (a peer that cannot be matched refused) first
    for job in jobs_to_run:
        if job.agent in PEERS and job.agent not in settings:
            settings[job.agent] = peer_settings(job)
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    ctx = mp.get_context("spawn")
    runs: list[LearnRun] = []
    queue = ctx.Queue()
    with ProcessPoolExecutor(
        max_workers=jobs,
        mp_context=ctx,
        initializer=init_worker,
        initargs=(queue, os.getpid()),
        max_tasks_per_child=1,  # a fresh process per run
    ) as pool:
        pending: set[Future[LearnRun]] = {pool.submit(_run_job_reporting, job) for job in jobs_to_run}
        while pending:
            done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            drain_reports(queue, progress)
            runs.extend(f.result() for f in done)
    drain_reports(queue, progress)
    runs.sort(key=lambda r: (AGENTS.index(r.agent), r.seed))
    summaries, ratios = summarize(runs, list(OURS), {name: peer.settings for name, peer in PEERS.items()})
    first = jobs_to_run[0]
    return LearnBenchResult(
        env=env_label(jobs_to_run),
        spec=first.spec_path,
        overrides=list(first.overrides),
        steps={j.agent: j.steps for j in jobs_to_run},
        eval_every=first.eval_every,
        eval_episodes=first.eval_episodes,
        train_every=first.train_every,
        jobs=jobs,
        threads_per_job=1,
        cpu_count=os.cpu_count(),
        cpu_model=cpu_model(),
        commit=git_state()[0],
        load_average_1min_before=round(load_before, 2),
        load_average_1min_after=round(os.getloadavg()[0], 2),
        wall_minutes=round((time.perf_counter() - t0) / 60, 2),
        peer_settings=settings,
        runs=runs,
        summaries=summaries,
        ratios=ratios,
    )
