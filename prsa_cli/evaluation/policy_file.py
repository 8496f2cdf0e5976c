"""``prsa eval --model``: evaluate a policy file (or a shipped policy) without any MLflow run.

The env is rebuilt from the training spec stored in the policy file (its observation,
reward and T_max), on the scenarios asked for (``all`` = the spec's evaluation envs), each
on its fixed, seeded task list, exactly as ``prsa eval`` runs a tracked run. ``--out DIR``
writes the same per-scenario artifacts as an evaluation run (records, trajectories, a
figure, a summary). ``--log`` records it in MLflow like any other evaluation: the policy
becomes a run of experiment ``policies`` (once per policy file), which is then evaluated
by the ordinary ``prsa eval`` path, so ``prsa table policies`` works on it.
"""

from __future__ import annotations

import functools
import hashlib
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from prsa_cli.experiments.evaluation import (
    Episode,
    load_scenario_world,
    make_env,
    parse_envs,
    rich_summary,
    run_scenario,
    summary_metrics,
    write_scenario,
)

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table as RichTable

    from prsa_cli.agents.policy_file import PolicyFile

POLICIES_EXPERIMENT = "policies"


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
        agent: Any = load_policy_file(policy, env)
        stats: list[dict[str, float]] = []
        from prsa_cli.safety import shield_episode_stats, summarize_shield_stats

        if guide:  # the map's global plan gives the sub-goals (docs/safety.md)
            from prsa_cli.planners.map_guide import GuidedPolicy

            agent = GuidedPolicy(agent)
        if shield:
            from prsa_cli.safety import ShieldedPolicy, shield_for

            agent = ShieldedPolicy(agent, shield_for(env))
        done = run_scenario(
            env, agent, scenario, world, episodes=n, task_seed=seed, repeats=config.evaluation.repeats,
            on_episode=functools.partial(shield_episode_stats, stats, agent) if shield else None,
        )  # fmt: skip
        env.close()
        all_episodes[scenario.label] = done
        per_env[scenario.label] = summary_metrics([e.record for e in done])
        if shield:
            per_env[scenario.label].update(summarize_shield_stats(stats))
        if out is not None:
            for folder in ("records", "trajectories", "figures"):
                (out / folder).mkdir(parents=True, exist_ok=True)
            write_scenario(out, policy.path.stem, spec.seed, scenario, world, done)
            if shield:
                from prsa_cli.fileio import atomic_write

                atomic_write(out / "shield" / f"{scenario.label}.json", json.dumps(stats, indent=1) + "\n")
    pooled = summary_metrics([e.record for eps in all_episodes.values() for e in eps])
    table = rich_summary(policy.path.stem, spec.seed, f"none: {policy.path.name}", per_env, pooled)
    return ModelEvaluation(policy, per_env, pooled, table, all_episodes)


def log_policy_evaluation(
    policy: PolicyFile,
    *,
    envs: str = "all",
    map_file: Path | None = None,
    episodes: int | None = None,
    task_seed: int | None = None,
    console: Console | None = None,
) -> str:
    """Record ``policy`` as a run of experiment ``policies`` (once per file content) and evaluate
    it through ``prsa eval``; returns the evaluation run id."""
    from prsa_cli.experiments.evaluation import evaluate_runs

    run_id = _policy_run(policy)
    return evaluate_runs(
        run_ids=[run_id],
        experiment=None,
        envs=envs,
        map_file=map_file,
        episodes=episodes,
        task_seed=task_seed,
        console=console,
    )[0].eval_run


def _policy_run(policy: PolicyFile) -> str:
    """The ``policies`` run of this policy file: found by its sha256, else created."""
    import torch

    from prsa_cli.agents import checkpoint as ckpt
    from prsa_cli.experiments.runner import create_train_run, prepare
    from prsa_cli.experiments.spec import ExperimentSpec, ReportSpec, RunSpec
    from prsa_cli.tracking import runs as tags
    from prsa_cli.tracking.store import Store

    digest = hashlib.sha256(policy.path.read_bytes()).hexdigest()
    store = Store.open(create=True)
    original = RunSpec.model_validate(policy.run_spec)
    config = original.configuration.model_copy(update={"name": policy.path.stem.replace(" ", "_")[:64]})
    spec = ExperimentSpec(name=POLICIES_EXPERIMENT, seeds=[original.seed], configurations=[config])
    plan = prepare(store, spec)
    found = store.client.search_runs(
        [plan.experiment_id], filter_string=f"tags.`{tags.POLICY_SHA}` = '{digest}'", max_results=1
    )
    if found:
        return str(found[0].info.run_id)
    run_spec = RunSpec(experiment=POLICIES_EXPERIMENT, seed=original.seed, configuration=config)
    run_id = create_train_run(
        store, run_spec, parent_id=plan.parents[config.name], report=ReportSpec(), config_index=0
    )
    payload = {
        "spec_hash": policy.spec_hash,
        "kind": policy.kind,
        "agent_config": policy.agent_config,
        "dims": list(policy.dims),
        "seed": original.seed,
        "threads": int(policy.agent_config.get("threads", 1)),
        "counters": {},
        "agent": {"actor": {k: torch.from_numpy(v.copy()) for k, v in policy.actor.items()}},
    }
    with tempfile.TemporaryDirectory(prefix="prsa-policy-") as tmp:
        ckpt.write_file(Path(tmp) / "model" / "final.pt", payload)
        store.client.log_artifacts(run_id, str(Path(tmp) / "model"), "model")
    store.client.set_tag(run_id, tags.MODE, "shipped")
    store.client.set_tag(run_id, tags.POLICY_SHA, digest)
    store.client.set_tag(run_id, tags.POLICY_FROM, policy.source_run)
    store.client.set_terminated(run_id, "FINISHED")
    return run_id
