"""``prsa eval --model``: evaluate a policy file (or a shipped policy) without any tracked run.

The env is rebuilt from the training spec stored in the policy file (its observation,
reward and T_max), on the scenarios asked for (``all`` = the spec's evaluation envs), each
on its fixed, seeded task list, exactly as ``prsa eval`` runs a tracked run. ``--out DIR``
writes the same per-scenario artifacts as an evaluation run (records, trajectories, a
figure, a summary). ``--log`` records it like any other evaluation
(:func:`prsa_cli.experiments.tracked_evaluation.log_policy_evaluation`).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.evaluation.artifacts import ARTIFACT_FOLDERS, rich_summary, write_scenario
from prsa_cli.evaluation.deployments import ShieldStats, after_episode, deployed
from prsa_cli.evaluation.episodes import (
    Episode,
    load_scenario_world,
    make_env,
    parse_envs,
    run_scenario,
)
from prsa_cli.evaluation.metrics import summary_metrics

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table as RichTable

    from prsa_cli.agents.policy_file import PolicyFile
    from prsa_cli.experiments.spec import Scenario
    from prsa_cli.simulator.geometry import WorldSpec


@dataclass
class ModelEvaluation:
    policy: PolicyFile
    per_env: dict[str, dict[str, float]]
    pooled: dict[str, float]
    table: RichTable
    episodes: dict[str, list[Episode]] = field(default_factory=dict)
    eval_run: str | None = None  # with --log


def evaluate_policy_file(
    policy: PolicyFile,
    *,
    envs: str = "all",
    map_file: Path | None = None,
    episodes: int | None = None,
    task_seed: int | None = None,
    out: Path | None = None,
    console: Console | None = None,
    shield: bool = False,
    guide: bool = False,
) -> ModelEvaluation:
    """Every scenario's fixed tasks with the deterministic policy; nothing is tracked.

    ``guide``: the policy drives to sub-goals on the map's global plan (:mod:`prsa_cli.planners.map_guide`).
    ``shield``: every action passes the safety shield (:mod:`prsa_cli.safety`); ``per_env``
    then also holds ``shield_rate`` (interventions per step) and ``shield_change`` (the mean
    change of action when it intervened), and ``--out`` gets ``shield/<env>.json`` per episode.
    """
    from prsa_cli.agents.policy_file import load_policy_file
    from prsa_cli.experiments.spec import RunSpec

    spec = RunSpec.model_validate(policy.run_spec)
    config = spec.configuration
    scenarios = parse_envs(envs, config, map_file)
    n = episodes or config.evaluation.episodes
    seed = config.evaluation.task_seed if task_seed is None else task_seed
    per_env: dict[str, dict[str, float]] = {}
    all_episodes: dict[str, list[Episode]] = {}
    for scenario in scenarios:
        world = load_scenario_world(scenario)
        env = make_env(config, world, seed=seed, scenario=scenario)
        driver, stats = deployed(load_policy_file(policy, env), env, shield, guide)
        done = run_scenario(
            env, driver, scenario, world, episodes=n, task_seed=seed, repeats=config.evaluation.repeats,
            on_episode=functools.partial(after_episode, driver=driver, stats=stats, advance=_no_progress),
        )  # fmt: skip
        env.close()
        all_episodes[scenario.label] = done
        per_env[scenario.label] = summary_metrics([e.record for e in done])
        if stats is not None:
            from prsa_cli.safety import summarize_shield_stats

            per_env[scenario.label].update(summarize_shield_stats(stats))
        if out is not None:
            _write_scenario(out, policy, spec.seed, scenario, world, done, stats)
    pooled = summary_metrics([e.record for eps in all_episodes.values() for e in eps])
    table = rich_summary(policy.path.stem, spec.seed, f"none: {policy.path.name}", per_env, pooled)
    return ModelEvaluation(policy, per_env, pooled, table, all_episodes)


def _no_progress(n: int) -> None:
    """``prsa eval --model`` draws no progress bar: its runs are short."""


def _write_scenario(
    out: Path,
    policy: PolicyFile,
    seed: int,
    scenario: Scenario,
    world: WorldSpec,
    done: list[Episode],
    stats: ShieldStats | None,
) -> None:
    """``--out DIR``: the artifacts an evaluation run would log, and the shield's statistics."""
    for folder in ARTIFACT_FOLDERS:
        (out / folder).mkdir(parents=True, exist_ok=True)
    write_scenario(out, policy.path.stem, seed, scenario, world, done)
    if stats is not None:
        from prsa_cli.fileio import atomic_write

        atomic_write(out / "shield" / f"{scenario.label}.json", json.dumps(stats, indent=1) + "\n")
