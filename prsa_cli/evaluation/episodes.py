"""Evaluation: each scenario's fixed, seeded task list, run with the deterministic policy.

The same loop serves ``prsa eval`` (learned agents from their logged model, planners
built from their config) and the periodic evaluation during training. Every episode
yields the env's :class:`~prsa_cli.env.metrics.EpisodeRecord` and the trajectory
(x, y per step), which are logged as artifacts of an MLflow evaluation run:

    records/<env>.json, records/<env>.csv   per-episode records (what tables recompute from)
    trajectories/<env>.json                 start, goal, outcome and the path of each episode
    summary.csv, summary.md                 metrics per env (also logged as metrics <env>/SR, ...)

Planners (APF, MoveBase) are run exactly like agents. A MoveBase that gives up stops
the robot and the episode runs on to T_max, ending "lost" as in the paper.
"""

from __future__ import annotations

import functools
import json
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import ValidationError

from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.errors import CheckpointError, InputError, NotFoundError
from prsa_cli.experiments.spec import (
    ConfigurationSpec,
    RunSpec,
    Scenario,
    SpecError,
    SpecProblem,
    WorldFile,
    error_message,
    load_run_spec,
)
from prsa_cli.tracking import runs as tags

if TYPE_CHECKING:
    from mlflow.entities import Run
    from rich.console import Console
    from rich.table import Table as RichTable

    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.geometry import Task, WorldSpec
    from prsa_cli.tracking.store import Store

MODEL_ARTIFACT = tags.MODEL_ARTIFACT
SUMMARY_METRICS = ("SR", "CR", "LR", "MNR", "MNS", "R_Ae", "MND", "MNT")


@dataclass(frozen=True)
class Episode:
    record: EpisodeRecord
    repeat: int
    xy: list[tuple[float, float]]
    note: str | None = None

    def trajectory_json(self) -> dict[str, Any]:
        r = self.record
        return {
            "task_id": r.task_id,
            "repeat": self.repeat,
            "start": [r.start_x, r.start_y, r.start_theta],
            "goal": [r.goal_x, r.goal_y],
            "outcome": r.outcome,
            "note": self.note,
            "xy": [[round(x, 3), round(y, 3)] for x, y in self.xy],
        }


# =========================================================================== env / policy
def load_scenario_world(scenario: Scenario) -> WorldSpec:
    from prsa_cli.simulator.catalog import load_world

    return load_world(scenario.world.ref)


def make_env(
    config: ConfigurationSpec,
    world: WorldSpec | str,
    *,
    dynamic_speed: float | None = None,
    seed: int | None = None,
    scenario: Scenario | None = None,
) -> MaplessNavEnv:
    """The navigation env of a configuration, in ``world``; a scenario's speed overrides the env's,
    and its sensor, speed cap and T_max (``lidar_beams``, ``v_cap``, ``max_episode_steps``) apply."""
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.lidar import LidarConfig

    env = config.env
    kwargs: dict[str, Any] = {}
    if env.goal_radius is not None:
        kwargs["goal_radius"] = env.goal_radius
    speed = dynamic_speed if dynamic_speed is not None else env.dynamic_speed
    observation: Any = config.observation
    t_max = env.max_episode_steps
    if scenario is not None:
        if scenario.dynamic_speed is not None and dynamic_speed is None:
            speed = scenario.dynamic_speed
        if scenario.max_episode_steps is not None:
            t_max = scenario.max_episode_steps
        if scenario.v_cap is not None:
            kwargs["v_cap"] = scenario.v_cap
        if scenario.lidar_beams is not None:
            trained = LidarConfig()
            kwargs["lidar"] = trained.model_copy(update={"n_beams": scenario.lidar_beams})
            if observation.kind == "raw":
                kwargs["scan_beams"] = trained.n_beams  # every training bearing, from the nearest beam
            else:  # the same sectors over the same angles, each pooling more beams
                from prsa_cli.env.observations import make_observation

                sectors = make_observation(observation, trained).scan_size
                fields = observation.model_dump(exclude={"k", "sectors"})
                observation = {**fields, "sectors": sectors, "strict_pooling": False}
    return MaplessNavEnv(
        world=world,
        observation=observation,
        reward=config.reward,
        max_episode_steps=t_max,
        lidar_noise=env.lidar_noise,
        dynamic_speed=speed,
        seed=seed,
        **kwargs,
    )


def fixed_tasks(world: WorldSpec, episodes: int, seed: int) -> list[Task]:
    from prsa_cli.simulator.tasks import evaluation_tasks

    return list(evaluation_tasks(world, episodes, seed))


def run_tasks(
    env: MaplessNavEnv,
    policy: Any,
    tasks: Sequence[Task],
    *,
    repeats: int = 1,
    seed: int = 0,
    on_episode: Callable[[Episode], None] | None = None,
    trajectories: bool = True,
) -> list[Episode]:
    """Run every task ``repeats`` times with ``policy``; episode ``k`` resets with ``seed + k``."""
    out: list[Episode] = []
    base: Any = env.unwrapped
    k = 0
    for repeat in range(repeats):
        for task_id, task in enumerate(tasks):
            obs, _ = env.reset(seed=seed + k, options={"task": task, "task_id": task_id})
            k += 1
            policy.reset(env)
            pose = base.sim.pose
            xy = [(float(pose[0]), float(pose[1]))] if trajectories else []
            while True:
                obs, _, terminated, truncated, info = env.step(policy.act(obs, env))
                if trajectories:
                    pose = base.sim.pose
                    xy.append((float(pose[0]), float(pose[1])))
                if terminated or truncated:
                    break
            note = getattr(policy, "give_up_reason", None)
            episode = Episode(info["episode_record"], repeat, xy, note if isinstance(note, str) else None)
            out.append(episode)
            if on_episode is not None:
                on_episode(episode)
    return out


def run_scenario(
    env: MaplessNavEnv,
    policy: Any,
    scenario: Scenario,
    world: WorldSpec,
    *,
    episodes: int,
    task_seed: int,
    repeats: int = 1,
    on_episode: Callable[[Episode], None] | None = None,
) -> list[Episode]:
    """A scenario's episodes: its fixed task list (``repeats`` times), or with ``waypoints`` its
    mission, one episode per leg (:mod:`prsa_cli.experiments.mission`), ``repeats`` times."""
    if scenario.waypoints is None:
        tasks = fixed_tasks(world, episodes, task_seed)
        return run_tasks(env, policy, tasks, repeats=repeats, seed=task_seed, on_episode=on_episode)
    from prsa_cli.experiments.legs import drive_legs

    out: list[Episode] = []
    for repeat in range(repeats):
        for leg in drive_legs(env, policy, scenario.waypoints, seed=task_seed + 1000 * repeat):
            episode = Episode(
                leg.record, repeat, leg.xy, "placed at the waypoint" if leg.intervention else None
            )
            out.append(episode)
            if on_episode is not None:
                on_episode(episode)
    return out


def scenario_episodes(scenario: Scenario, episodes: int) -> int:
    """Episodes one pass over ``scenario`` runs: its task list, or its mission's legs."""
    return episodes if scenario.waypoints is None else len(scenario.waypoints) - 1


def summary_metrics(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """The paper's metrics of ``records`` (rates as fractions, as :mod:`prsa_cli.env.metrics` gives them)."""
    s = m.summarize(records)
    return {
        "SR": s.sr,
        "CR": s.cr,
        "LR": s.lr,
        "MNR": s.mnr,
        "MNS": s.mns,
        "R_Ae": s.r_ae,
        "MND": s.mnd,
        "MNT": s.mnt,
        "episodes": float(s.episodes),
    }


# =========================================================================== prsa eval
@dataclass
class Target:
    """One training run to evaluate, with everything resolved before any run is created."""

    run: Run
    spec: RunSpec
    scenarios: list[Scenario]
    episodes: int
    task_seed: int
    repeats: int
    model: Path | None  # None for planners
    shield: bool = False
    guide: bool = False

    @property
    def variant(self) -> str:
        return "+".join(part for part, on in (("guide", self.guide), ("shield", self.shield)) if on)


@dataclass
class EvalOutcome:
    source_run: str
    eval_run: str
    configuration: str
    seed: int
    metrics: dict[str, dict[str, float]]  # env -> metric -> value
    table: RichTable
    experiment: str = ""  # the MLflow experiment of the evaluated run


def parse_envs(text: str, config: ConfigurationSpec, map_file: Path | None) -> list[Scenario]:
    """``all`` / ``train,senv1,denv0@0.2`` / ``--map FILE`` → validated scenarios (InputError if bad)."""
    if map_file is not None:
        if not map_file.is_file():
            raise InputError(
                f"--map {map_file}: file not found. Fix: give a ROS map (.yaml) or a world (.toml)."
            )
        label = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in map_file.stem) or "map"
        return [Scenario(label=label, world=WorldFile(path=str(map_file.resolve())))]
    if text.strip() == "all":
        return list(config.evaluation.envs)
    known = {s.label: s for s in [*config.training.eval_envs, *config.evaluation.envs]}
    out: list[Scenario] = []
    for token in [t.strip() for t in text.split(",") if t.strip()]:
        if token in known:
            out.append(known[token])
            continue
        try:
            out.append(Scenario.model_validate(token))
        except ValidationError as exc:
            problems = [SpecProblem("--envs", token, error_message(e)) for e in exc.errors()]
            raise SpecError("--envs", problems) from None
    if not out:
        raise InputError("--envs is empty. Fix: --envs all, or a comma list such as train,senv1")
    labels = [s.label for s in out]
    if len(set(labels)) != len(labels):
        raise InputError(f"--envs {text}: an env is listed twice")
    return out


def _train_runs_of(store: Store, run_ids: Sequence[str], experiment: str | None) -> list[Run]:
    from prsa_cli.experiments.tables import latest_train_runs

    found: list[Run] = []
    for rid in run_ids:
        if rid == "latest":  # every seed and configuration of the experiment trained last
            newest = tags.all_runs(store, run_type="train")
            if not newest:
                raise NotFoundError("--run latest: there is no training run yet. Fix: prsa train SPEC first.")
            found.extend(latest_train_runs(store, newest[0].data.tags.get(tags.EXPERIMENT, "")))
            continue
        run = tags.get_run(store, rid)
        kind = run.data.tags.get(tags.RUN_TYPE)
        if kind == "config":
            children = [
                r
                for r in tags.all_runs(store, run_type="train")
                if r.data.tags.get(tags.PARENT) == run.info.run_id and r.info.status == "FINISHED"
            ]
            if not children:
                raise NotFoundError(
                    f"configuration run {run.info.run_id} has no finished training run to evaluate."
                )
            found.extend(children)
        elif kind == "train":
            found.append(run)
        else:
            raise InputError(
                f"run {run.info.run_id} is a{'n ' + kind if kind else ' non-prsa'} run, not a training run. "
                "Fix: pass the id of a training run (prsa runs lists them)."
            )
    if experiment is not None:
        runs = latest_train_runs(store, experiment)
        if not runs:
            raise NotFoundError(f"MLflow experiment '{experiment}' has no finished training run to evaluate.")
        found.extend(runs)
    unique = {r.info.run_id: r for r in found}
    return list(unique.values())


def _target(
    store: Store,
    run: Run,
    envs: str,
    map_file: Path | None,
    episodes: int | None,
    task_seed: int | None,
    shield: bool | None = None,
    guide: bool | None = None,
) -> Target:
    rid = run.info.run_id
    status = tags.display_status(run)
    if status != "FINISHED":
        raise InputError(
            f"run {rid} is {status}, not FINISHED. Fix: "
            + (
                "resume it first (prsa resume --run " + rid + ")."
                if status in ("KILLED", "FAILED", "stale")
                else "wait for it to finish."
            )
        )
    spec_path = store.fetch_artifact(run, "spec.json")
    if spec_path is None:
        raise NotFoundError(f"run {rid} has no spec.json artifact; it was not made by prsa train.")
    spec = load_run_spec(spec_path.read_text(encoding="utf-8"), f"run {rid}: spec.json")
    config = spec.configuration
    scenarios = parse_envs(envs, config, map_file)
    for scenario in scenarios:  # a malformed world/map file fails here, before any run is created
        load_scenario_world(scenario)
    model: Path | None = None
    if not config.evaluation_only:
        model = store.fetch_artifact(run, MODEL_ARTIFACT)
        if model is None:
            raise CheckpointError(
                f"run {rid} has no {MODEL_ARTIFACT} artifact (the final policy); it cannot be "
                "evaluated. Fix: resume or retrain it."
            )
    return Target(
        run=run,
        spec=spec,
        scenarios=scenarios,
        episodes=episodes or config.evaluation.episodes,
        task_seed=config.evaluation.task_seed if task_seed is None else task_seed,
        repeats=config.evaluation.repeats,
        model=model,
        shield=config.evaluation.shield if shield is None else shield,
        guide=(config.evaluation.guide == "map" if guide is None else guide) and not config.evaluation_only,
    )


def make_policy(config: ConfigurationSpec, model: Path | None, env: MaplessNavEnv) -> Any:
    """The deterministic evaluation policy: a planner, or the agent of a logged model file."""
    if config.evaluation_only:
        from prsa_cli.planners import make_planner

        return make_planner(config.algorithm)  # type: ignore[arg-type]
    import torch

    from prsa_cli.agents.trainer import load_policy

    torch.set_num_threads(getattr(config.algorithm, "threads", 1))
    assert model is not None
    return load_policy(model, env)


def evaluate_runs(
    *,
    run_ids: Sequence[str],
    experiment: str | None,
    envs: str = "all",
    map_file: Path | None = None,
    episodes: int | None = None,
    task_seed: int | None = None,
    console: Console | None = None,
    shield: bool | None = None,
    guide: bool | None = None,
) -> list[EvalOutcome]:
    """``prsa eval``: evaluate training runs; one MLflow evaluation run per training run.

    ``shield`` / ``guide`` (None: as the run's spec says) deploy the policy through the safety
    shield and/or on the map's global plan; such an evaluation is tagged with its variant, and
    tables use only the evaluations of the variant their configuration declares."""
    from prsa_cli.tracking.store import Store

    store = Store.open(create=False)
    targets = [
        _target(store, run, envs, map_file, episodes, task_seed, shield, guide)
        for run in _train_runs_of(store, run_ids, experiment)
    ]
    return [_evaluate(store, target, console) for target in targets]


def _evaluate(store: Store, target: Target, console: Console | None) -> EvalOutcome:
    """One ``prsa eval`` run: every scenario's fixed tasks, logged as metrics and artifacts."""
    from prsa_cli.tracking.logger import RunLogger

    spec, config = target.spec, target.spec.configuration
    eval_id = _create_eval_run(store, target)
    logger = RunLogger(store.client, eval_id)
    status = "FAILED"
    per_env: dict[str, dict[str, float]] = {}
    pooled_records: list[EpisodeRecord] = []
    try:
        with tempfile.TemporaryDirectory(prefix="prsa-eval-") as tmp:
            out = Path(tmp)
            for folder in ("records", "trajectories", "figures"):
                (out / folder).mkdir()
            policy = None
            total = sum(scenario_episodes(sc, target.episodes) for sc in target.scenarios) * target.repeats
            with _EvalProgress(console, f"eval {config.display} s{spec.seed}", total) as advance:
                for scenario in target.scenarios:
                    world = load_scenario_world(scenario)
                    env = make_env(config, world, seed=target.task_seed, scenario=scenario)
                    if policy is None:  # one policy for every scenario (a model is loaded once)
                        policy = make_policy(config, target.model, env)
                    driver, shield_stats = deployed(policy, env, target.shield, target.guide)
                    episodes = run_scenario(
                        env,
                        driver,
                        scenario,
                        world,
                        episodes=target.episodes,
                        task_seed=target.task_seed,
                        repeats=target.repeats,
                        on_episode=functools.partial(
                            _after_episode, driver=driver, stats=shield_stats, advance=advance
                        ),
                    )
                    env.close()
                    write_scenario(out, config.display, spec.seed, scenario, world, episodes)
                    records = [e.record for e in episodes]
                    pooled_records += records
                    per_env[scenario.label] = summary_metrics(records)
                    if shield_stats is not None:
                        from prsa_cli.safety import summarize_shield_stats

                        per_env[scenario.label].update(summarize_shield_stats(shield_stats))
                        (out / "shield").mkdir(exist_ok=True)
                        (out / "shield" / f"{_safe(scenario.label)}.json").write_text(
                            json.dumps(shield_stats)
                        )
                    logger.log_metrics(
                        {f"{scenario.label}/{k}": v for k, v in per_env[scenario.label].items()}, 0
                    )
            pooled = summary_metrics(pooled_records)
            logger.log_metrics({f"all/{k}": v for k, v in pooled.items()}, 0)
            (out / "summary.csv").write_text(_summary_csv(per_env, pooled))
            (out / "summary.md").write_text(_summary_md(config.display, spec.seed, per_env, pooled))
            logger.flush()
            store.client.log_artifacts(eval_id, str(out))
        status = "FINISHED"
    except KeyboardInterrupt:
        status = "KILLED"
        raise
    finally:
        logger.close()
        store.client.set_terminated(eval_id, status)
        tags.span_children(store, eval_id)
    table = rich_summary(config.display, spec.seed, eval_id, per_env, pooled)
    experiment = target.run.data.tags.get(tags.EXPERIMENT, "")
    return EvalOutcome(target.run.info.run_id, eval_id, config.display, spec.seed, per_env, table, experiment)


def deployed(
    policy: Any, env: MaplessNavEnv, shield: bool, guide: bool
) -> tuple[Any, list[dict[str, float]] | None]:
    """``policy`` as deployed: driving to sub-goals on the map's plan (``guide``), and/or through
    the safety shield (``shield``; then also the list its per-episode statistics go into)."""
    driver = policy
    if guide:
        from prsa_cli.planners.map_guide import GuidedPolicy

        driver = GuidedPolicy(driver)
    if not shield:
        return driver, None
    from prsa_cli.safety import ShieldedPolicy, shield_for

    return ShieldedPolicy(driver, shield_for(env)), []


def _after_episode(
    episode: Episode, *, driver: Any, stats: list[dict[str, float]] | None, advance: Callable[[int], None]
) -> None:
    if stats is not None:
        from prsa_cli.safety import shield_episode_stats

        shield_episode_stats(stats, driver, episode)
    advance(1)


def _create_eval_run(store: Store, target: Target) -> str:
    """The evaluation run, a child of the training run it evaluates, with its tags and params."""
    from mlflow.entities import Param

    from prsa_cli.tracking.provenance import hostname

    run, spec, config = target.run, target.spec, target.spec.configuration
    labels = [s.label for s in target.scenarios]
    eval_tags = {
        tags.RUN_TYPE: "eval",
        tags.SOURCE_RUN: run.info.run_id,
        tags.PARENT: run.info.run_id,
        tags.EXPERIMENT: run.data.tags.get(tags.EXPERIMENT, ""),
        tags.CONFIGURATION: config.name,
        tags.SEED: str(spec.seed),
        tags.SPEC_HASH: spec.spec_hash,
        tags.ENVS: json.dumps(labels),
        tags.HOST: hostname(),
        tags.LABEL: config.display,
        tags.CONFIG_INDEX: run.data.tags.get(tags.CONFIG_INDEX, "0"),
        tags.RUN_NAME: f"eval-{config.name}-s{spec.seed}",
    }
    if target.variant:
        eval_tags[tags.EVAL_VARIANT] = target.variant
        eval_tags[tags.RUN_NAME] += f"-{target.variant}"
    eval_id = str(store.client.create_run(run.info.experiment_id, tags=eval_tags).info.run_id)
    params = {"episodes": target.episodes, "task_seed": target.task_seed, "repeats": target.repeats}
    store.client.log_batch(
        eval_id, params=[*(Param(k, str(v)) for k, v in params.items()), Param("envs", ",".join(labels))]
    )
    return eval_id


def write_scenario(
    out: Path, display: str, seed: int, scenario: Scenario, world: WorldSpec, episodes: Sequence[Episode]
) -> None:
    """One scenario's artifacts: the per-episode records, the trajectories and a figure."""
    from prsa_cli.experiments.figures import draw_eval_trajectories

    records = [e.record for e in episodes]
    safe = _safe(scenario.label)
    m.write_records_json(records, out / "records" / f"{safe}.json")
    m.write_records_csv(records, out / "records" / f"{safe}.csv")
    trajectories = {
        "env": scenario.label,
        "world": scenario.world.ref,
        "dynamic_speed": scenario.dynamic_speed,
        "episodes": [e.trajectory_json() for e in episodes],
    }
    (out / "trajectories" / f"{safe}.json").write_text(json.dumps(trajectories))
    draw_eval_trajectories(
        out / "figures" / f"{safe}.png",
        world,
        [e.trajectory_json() for e in episodes[:20]],
        f"{display}, seed {seed}, {scenario.label}",
    )


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_.@" else "_" for ch in name)


def _fmt(key: str, value: float) -> str:
    if not np.isfinite(value):
        return "n/a"
    if key in ("SR", "CR", "LR"):
        return f"{value * 100:.1f}%"
    if key == "episodes":
        return f"{int(value)}"
    return f"{value:.3f}"


def _summary_csv(per_env: dict[str, dict[str, float]], pooled: dict[str, float]) -> str:
    keys = [*SUMMARY_METRICS, "episodes"]
    lines = [",".join(["env", *keys])]
    for label, values in [*per_env.items(), ("all", pooled)]:
        lines.append(",".join([label, *[repr(values[k]) for k in keys]]))
    return "\n".join(lines) + "\n"


def _summary_md(
    config: str, seed: int, per_env: dict[str, dict[str, float]], pooled: dict[str, float]
) -> str:
    keys = [*SUMMARY_METRICS, "episodes"]
    lines = [
        f"**{config}, seed {seed}**",
        "",
        "| env | " + " | ".join(keys) + " |",
        "|" + "---|" * (len(keys) + 1),
    ]
    for label, values in [*per_env.items(), ("all", pooled)]:
        lines.append(f"| {label} | " + " | ".join(_fmt(k, values[k]) for k in keys) + " |")
    return "\n".join(lines) + "\n"


def rich_summary(
    config: str, seed: int, eval_id: str, per_env: dict[str, dict[str, float]], pooled: dict[str, float]
) -> RichTable:
    from rich.table import Table as RichTable

    keys = [*SUMMARY_METRICS, "episodes"]
    table = RichTable(title=f"{config}, seed {seed} (evaluation run {eval_id})")
    table.add_column("env")
    for k in keys:
        table.add_column(k, justify="right")
    for label, values in [*per_env.items(), ("all", pooled)]:
        table.add_row(label, *[_fmt(k, values[k]) for k in keys])
    return table


class _EvalProgress:
    """A rich progress bar on a terminal, nothing otherwise; ``advance(n)`` either way."""

    def __init__(self, console: Console | None, description: str, total: int) -> None:
        self.console, self.description, self.total = console, description, total
        self._progress: Any = None
        self._task: Any = None
        self._t0 = time.monotonic()

    def __enter__(self) -> Callable[[int], None]:
        if self.console is not None and self.console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("episodes"),
                TimeRemainingColumn(),
                console=self.console,
                transient=True,
            )
            self._progress.start()
            self._task = self._progress.add_task(self.description, total=self.total)
        return self.advance

    def advance(self, n: int) -> None:
        if self._progress is not None:
            self._progress.advance(self._task, n)

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.stop()
