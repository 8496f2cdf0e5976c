"""``prsa bench learn``'s verdict: the evaluation curve of each run, the time each agent took to
reach SR 0.9 (median and worst seed), and the ratios to the peers against the required ones.

A ratio compares a peer's *median* time to 0.9 with our agent's *worst* seed, so one lucky
seed cannot make the claim; a target is met only if every seed of ours also ends at SR ≥ 0.9.
Each ratio names the peer's settings: ``defaults`` (its library's own hyperparameters) or
``matched`` (our ``sac``'s), so a speed-up from tuning is not read as one from the code.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from typing import Literal

from pydantic import BaseModel

THRESHOLDS: tuple[float, ...] = (0.8, 0.9)  # success rates whose first crossing each run records
# the required speed: our worst seed's time to SR 0.9 at most 1/target of the peer's median
TARGETS: dict[str, dict[str, float]] = {"irsac": {"sbx_sac": 2.0}, "sac": {"sbx_sac": 4.0}}
Settings = Literal["defaults", "matched"]  # a peer's hyperparameters: its library's, or our sac's


class EvalPoint(BaseModel):
    step: int
    train_s: float  # training wall time up to this step, evaluations excluded
    sr: float
    cr: float
    lr: float


class LearnRun(BaseModel):
    agent: str
    seed: int
    steps: int
    points: list[EvalPoint]
    steps_to: dict[str, int | None]  # threshold ("0.8") -> first env step with SR ≥ it
    minutes_to: dict[str, float | None]
    final_sr: float
    train_minutes: float
    eval_seconds: float  # time spent evaluating, off the clock


class AgentSummary(BaseModel):
    agent: str
    seeds: list[int]
    minutes_to_09: list[float | None]
    median_minutes_to_09: float | None  # None when a seed never reached 0.9
    worst_minutes_to_09: float | None
    final_sr: list[float]
    final_all_ge_09: bool


class PeerRatio(BaseModel):
    agent: str
    peer: str
    settings: Settings  # the peer's: "defaults" (its library's) or "matched" (our sac's)
    peer_median_minutes: float | None
    agent_worst_minutes: float | None
    ratio: float | None  # peer median / agent worst: > 1 means our worst seed was faster
    target: float | None
    met: bool | None


def first_crossing(points: Sequence[EvalPoint], threshold: float) -> EvalPoint | None:
    """The first evaluation whose SR is ≥ ``threshold`` (None: never)."""
    return next((p for p in points if p.sr >= threshold - 1e-12), None)


def summarize(
    runs: Sequence[LearnRun], ours: Sequence[str], peers: Mapping[str, Settings]
) -> tuple[list[AgentSummary], list[PeerRatio]]:
    """Per-agent medians and worst seeds, and the ratio of each of ``ours`` to each of ``peers``
    (name → its settings) that ran, in that order: median peer / worst ours."""
    by_agent: dict[str, list[LearnRun]] = {}
    for run in runs:
        by_agent.setdefault(run.agent, []).append(run)
    summaries = [_agent_summary(agent, agent_runs) for agent, agent_runs in by_agent.items()]
    by_name = {s.agent: s for s in summaries}
    ratios = [
        _peer_ratio(by_name[agent], by_name[peer], settings)
        for agent in ours
        if agent in by_name
        for peer, settings in peers.items()
        if peer in by_name
    ]
    return summaries, ratios


def _agent_summary(agent: str, runs: list[LearnRun]) -> AgentSummary:
    runs = sorted(runs, key=lambda r: r.seed)
    times = [r.minutes_to["0.9"] for r in runs]
    reached = [t for t in times if t is not None]
    all_reached = len(reached) == len(times)
    return AgentSummary(
        agent=agent,
        seeds=[r.seed for r in runs],
        minutes_to_09=times,
        median_minutes_to_09=round(statistics.median(reached), 3) if all_reached else None,
        worst_minutes_to_09=round(max(reached), 3) if all_reached else None,
        final_sr=[r.final_sr for r in runs],
        final_all_ge_09=all(r.final_sr >= 0.9 - 1e-12 for r in runs),
    )


def _peer_ratio(ours: AgentSummary, peer: AgentSummary, settings: Settings) -> PeerRatio:
    peer_median, ours_worst = peer.median_minutes_to_09, ours.worst_minutes_to_09
    ratio = None if peer_median is None or ours_worst is None else round(peer_median / ours_worst, 3)
    target = TARGETS.get(ours.agent, {}).get(peer.agent)
    met = None
    if target is not None:  # fast enough, and still ≥ 0.9 at the end, for every seed
        met = ratio is not None and ratio >= target and ours.final_all_ge_09
    return PeerRatio(
        agent=ours.agent,
        peer=peer.agent,
        settings=settings,
        peer_median_minutes=peer_median,
        agent_worst_minutes=ours_worst,
        ratio=ratio,
        target=target,
        met=met,
    )
