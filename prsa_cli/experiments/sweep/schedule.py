"""The order of a sweep's jobs: what each is expected to cost, and the list schedule that the
driver follows and the plan's expected makespan simulates.

Order. A job whose configuration takes its policy from another (``policy_from``) waits for that
configuration's job of the same seed when the sweep holds it. Among the jobs whose wait is over,
the longest expected starts first (``order = "longest"``: list scheduling, longest processing time
first); ``order = "spec"`` keeps the order of the specs (experiment by experiment, configuration-
major). The order decides only when a job starts: each job is its own process with its own seed.

Expected cost [s] of a job = its training part + (with ``--eval``) its evaluation part, each
taken, when the tracking store has them, from the runs of the same configuration (config hash:
the configuration and its MLflow experiment, any seed) as the median of their recorded wall
times (start to end, as ``prsa cost`` counts them); otherwise from :func:`spec_estimate_s`.
"""

from __future__ import annotations

import heapq
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, TypeVar

if TYPE_CHECKING:
    from prsa_cli.experiments.spec import ConfigurationSpec, Scenario

Order = Literal["longest", "spec"]
T = TypeVar("T")

# The estimate from the spec, when the store has no finished run of the configuration. Every
# constant is a median of docs/reproduction/cost.md (the committed 3-seed runs as they ran on the
# 2-core VM, often two side by side), per seed: a rough figure, good for an order, not a forecast.
STEPS_PER_S = {  # [env steps/s] of training, periodic evaluations included
    "irsac": 114.5,  # 160k steps in 23.3 min: median of table4 x4, table3 irsac-r2, irsac-r3
    "sac": 84.7,  # 160k in 31.5 min: median of table3 sac-r1..r3, fig10 ipaprec-sac, sac-sp
    "td3": 60.9,  # 160k in 43.8 min: fig10 itd3-cln
}
EPISODE_S = {  # [s] per evaluation episode (a mission: per leg) at a T_max of 500 steps
    "learned": 0.08,  # median over table3, table4, fig10's learned rows (0.02-0.23)
    "apf": 0.09,  # fig10 apf: 1.3 min for 3 x 300 episodes
    "movebase": 0.45,  # fig10 movebase: 6.8 min for 3 x 300 episodes
}
T_MAX_REFERENCE = 500  # [steps] the T_max of those episodes; a scenario's own T_max scales its time
SHIELD_FACTOR = 1.3  # the shield's 78 us a step (prsa bench shield) over a ~300-step episode of 0.08 s
GUIDE_FACTOR = 4.5  # with the shield, 5.8x: 0.75 s against 0.13 s an episode (experiments.toml, robustness)
SETUP_S = 5.0  # [s] a run that is not trained: its records, a reused policy's files


@dataclass(frozen=True)
class Expected:
    """A job's expected wall time [s] and where each part came from ("store" or "spec")."""

    train_s: float
    eval_s: float
    source: str

    @property
    def seconds(self) -> float:
        return self.train_s + self.eval_s


NOTHING = Expected(0.0, 0.0, "none")


@dataclass
class History:
    """The recorded wall times [s] of one configuration's finished runs (any seed)."""

    train_s: list[float] = field(default_factory=list)
    eval_s: list[float] = field(default_factory=list)


# =========================================================================== expected cost
def episode_s(config: ConfigurationSpec, scenario: Scenario) -> float:
    """[s] expected of one evaluation episode (one leg of a mission) of ``config`` in ``scenario``."""
    kind = config.algorithm.kind
    base = EPISODE_S.get(kind, EPISODE_S["learned"])
    if config.evaluation.shield:
        base *= SHIELD_FACTOR
    if config.evaluation.guide == "map" and not config.evaluation_only:
        base *= GUIDE_FACTOR
    t_max = scenario.max_episode_steps or config.env.max_episode_steps
    return base * t_max / T_MAX_REFERENCE


def evaluation_estimate_s(config: ConfigurationSpec) -> float:
    """[s] of ``prsa eval`` on the configuration's evaluation envs: episodes x repeats per scenario
    (a mission scenario: its legs)."""
    evaluation = config.evaluation
    total = 0.0
    for scenario in evaluation.envs:
        episodes = len(scenario.waypoints) - 1 if scenario.waypoints else evaluation.episodes
        total += episodes * evaluation.repeats * episode_s(config, scenario)
    return total


def training_estimate_s(config: ConfigurationSpec) -> float:
    """[s] of the training part: total_steps at the algorithm's rate; a run that is not trained
    (a planner, a ``policy_from`` configuration) only records itself."""
    if config.evaluation_only or config.policy_from is not None:
        return SETUP_S
    rate = STEPS_PER_S.get(config.algorithm.kind, min(STEPS_PER_S.values()))
    return config.training.total_steps / rate


def spec_estimate_s(config: ConfigurationSpec, *, evaluate: bool) -> float:
    """[s] of a fresh job of ``config`` from its spec alone (the documented constants above)."""
    return training_estimate_s(config) + (evaluation_estimate_s(config) if evaluate else 0.0)


def expected(
    config: ConfigurationSpec,
    history: History | None,
    *,
    train_left: float,
    evaluate: bool,
) -> Expected:
    """The expected cost of a job: ``train_left`` is the fraction of its training still to do
    (1 fresh, 0 already trained, between for a resumed run)."""
    history = history or History()
    sources = set()
    train = 0.0
    if train_left > 0:
        if history.train_s:
            train, where = statistics.median(history.train_s), "store"
        else:
            train, where = training_estimate_s(config), "spec"
        train *= train_left
        sources.add(where)
    evaluation = 0.0
    if evaluate:
        if history.eval_s:
            evaluation, where = statistics.median(history.eval_s), "store"
        else:
            evaluation, where = evaluation_estimate_s(config), "spec"
        sources.add(where)
    return Expected(train, evaluation, "+".join(sorted(sources)) or "none")


# =========================================================================== the schedule
def dispatch_order(items: Sequence[T], seconds: Callable[[T], float], order: Order) -> list[T]:
    """The queue the driver starts jobs from: longest expected first (ties: as given), or as given."""
    if order == "spec":
        return list(items)
    ranked = sorted(range(len(items)), key=lambda i: (-seconds(items[i]), i))
    return [items[i] for i in ranked]


def first_ready(queue: Sequence[T], ready: Callable[[T], bool]) -> int | None:
    """The index of the first job of ``queue`` whose wait is over, if any."""
    return next((i for i, item in enumerate(queue) if ready(item)), None)


@dataclass(frozen=True)
class Schedule:
    """Start and end [s] of each job of a simulated list schedule, in the order given."""

    starts: list[float]
    ends: list[float]

    @property
    def makespan(self) -> float:
        return max(self.ends, default=0.0)


def simulate(durations: Sequence[float], waits: Sequence[Sequence[int]], workers: int) -> Schedule:
    """List scheduling of jobs given in queue order on ``workers`` identical workers.

    ``waits[i]`` are the indices of the jobs job ``i`` must wait for. Whenever a worker is free,
    it takes the first job of the queue whose waits are over (the driver's rule,
    :func:`first_ready`); a computation over the expected durations, not a timing.
    """
    if workers < 1:
        raise ValueError("workers must be >= 1")
    n = len(durations)
    starts, ends = [0.0] * n, [0.0] * n
    done: set[int] = set()
    queue = list(range(n))
    running: list[tuple[float, int]] = []  # (end, job) heap
    now = 0.0
    while queue or running:
        while len(running) < workers:
            pick = first_ready(queue, lambda j: all(w in done for w in waits[j]))
            if pick is None:
                break
            job = queue.pop(pick)
            starts[job], ends[job] = now, now + durations[job]
            heapq.heappush(running, (ends[job], job))
        if not running:  # what is left waits for a job that is not in the list
            raise ValueError(f"jobs {queue} wait for jobs that never run")
        now, job = heapq.heappop(running)
        done.add(job)
        while running and running[0][0] == now:  # every job that ends at the same time
            done.add(heapq.heappop(running)[1])
    return Schedule(starts, ends)


def lower_bound(durations: Sequence[float], waits: Sequence[Sequence[int]], workers: int) -> float:
    """No schedule on ``workers`` is shorter: the total over the workers, or the longest chain."""
    chain = [0.0] * len(durations)
    for i in range(len(durations)):  # a job waits only for jobs that wait for none (policy_from)
        chain[i] = durations[i] + max((durations[w] for w in waits[i]), default=0.0)
    return max(sum(durations) / workers, max(chain, default=0.0))
