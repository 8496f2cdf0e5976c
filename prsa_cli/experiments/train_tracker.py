"""What a tracked training run does beside the trainer: metrics, periodic evaluation, models, progress.

:class:`Tracker` is the trainer's callback. It logs every episode's curves (``charts/*``,
``train/*``), evaluates the deterministic policy on the fixed tasks of every
``training.eval_envs`` scenario each ``eval_every`` steps (``eval/<env>/SR``, ...), and
uploads the policy alone (no replay buffer) at the milestones (``model/step_<N>.pt``) and
at the end (``model/final.pt``). :func:`stop_on_signals` turns SIGINT/SIGTERM into the
trainer's stop flag, so an interrupted run checkpoints and ends KILLED (resumable).
"""

from __future__ import annotations

import contextlib
import math
import tempfile
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.agents.trainer import Callback
from prsa_cli.evaluation.episodes import fixed_tasks, load_scenario_world, make_env, run_tasks
from prsa_cli.evaluation.metrics import summary_metrics
from prsa_cli.experiments.spec import RunSpec
from prsa_cli.progress import ProgressBar
from prsa_cli.signals import on_stop_signals
from prsa_cli.tracking import tags, writes

if TYPE_CHECKING:
    from rich.console import Console

    from prsa_cli.agents.trainer import EpisodeStats, Trainer
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.geometry import Task
    from prsa_cli.tracking.logger import RunLogger
    from prsa_cli.tracking.store import Store

EVAL_METRICS = ("SR", "CR", "LR", "MNR", "MNS", "R_Ae")  # logged per periodic evaluation


class TrainingProgress:
    """One training run's progress bar: steps, steps/s and the last periodic SR."""

    def __init__(self, console: Console | None, description: str, total: int) -> None:
        self.sps: float | None = None
        self.last_sr: float | None = None
        self._bar = ProgressBar(
            console, description, total, unit="steps", announce=f"training {description}: {total:,} steps"
        )

    def update(self, step: int) -> None:
        sps = f"{self.sps:,.0f} steps/s" if self.sps else ""
        sr = f"last eval SR {self.last_sr * 100:.0f}%" if self.last_sr is not None else ""
        self._bar.update(step, "  ".join(part for part in (sps, sr) if part))

    def stop(self) -> None:
        self._bar.stop()


def _next_after(step: int, points: list[int]) -> float:
    later = [p for p in sorted(points) if p > step]
    return later[0] if later else math.inf


class Tracker(Callback):
    """Trainer callback: metrics to MLflow, periodic fixed-task evaluation, milestones, progress."""

    def __init__(
        self, store: Store, run_id: str, run_spec: RunSpec, logger: RunLogger, progress: TrainingProgress
    ) -> None:
        self.store, self.run_id, self.spec = store, run_id, run_spec
        self.logger, self.progress = logger, progress
        self.training = run_spec.configuration.training
        self.trainer: Trainer | None = None
        self.next_eval: float = 0
        self.next_milestone: float = 0
        self.last_eval_step = -1
        self.last_sr: float | None = None
        self._eval_envs: list[tuple[str, MaplessNavEnv, list[Task]]] | None = None

    def attach(self, trainer: Trainer) -> None:
        self.trainer = trainer
        step = trainer.global_step
        every = self.training.eval_every
        self.next_eval = (step // every + 1) * every if every else math.inf
        self.next_milestone = _next_after(step, self.training.milestones)

    # ---- Trainer callback hooks
    def on_episode_end(self, episode: EpisodeStats) -> None:
        step = episode.global_step
        metrics = {
            "charts/episodic_return": episode.episode_return,
            "charts/episode_length": float(episode.length),
        }
        record = episode.info.get("episode_record")
        if record is not None:
            metrics["train/R_Ae"] = record.reward_mean
            metrics["train/total_risk"] = record.risk_total
            metrics["train/success"] = 1.0 if record.outcome == "success" else 0.0
            metrics["train/collision"] = 1.0 if record.outcome == "collision" else 0.0
        self.logger.log_metrics(metrics, step)
        self.logger.set_tags({tags.STEP: str(step)})
        self.progress.update(step)
        if step >= self.next_milestone:
            self.upload_model(f"model/step_{step:09d}.pt")
            self.next_milestone = _next_after(step, self.training.milestones)
        if step >= self.next_eval:
            self.evaluate(step)
            while self.next_eval <= step:
                self.next_eval += self.training.eval_every

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        if "charts/SPS" in metrics:
            self.progress.sps = metrics["charts/SPS"]
        self.logger.log_metrics(dict(metrics), global_step)
        self.progress.update(global_step)

    def before_checkpoint(self, global_step: int) -> None:
        # Without this, a SIGKILL after the checkpoint file lands but before the logger's next
        # 2 s batch loses the metrics of the steps just before it: the resume does not retrace them.
        self.logger.flush()

    def on_checkpoint(self, global_step: int, path: Path) -> None:
        self.logger.set_tags({tags.CHECKPOINT: str(path), tags.CHECKPOINT_STEP: str(global_step)})

    # ---- evaluation and models
    def _scenarios(self) -> list[tuple[str, MaplessNavEnv, list[Task]]]:
        if self._eval_envs is None:
            config = self.spec.configuration
            self._eval_envs = []
            for scenario in self.training.eval_envs:
                world = load_scenario_world(scenario)
                env = make_env(config, world, seed=0, scenario=scenario)
                tasks = fixed_tasks(world, self.training.eval_episodes, config.evaluation.task_seed)
                self._eval_envs.append((scenario.label, env, tasks))
        return self._eval_envs

    def evaluate(self, step: int) -> None:
        """The fixed tasks of every ``training.eval_envs`` scenario, deterministic policy."""
        from gymnasium import spaces

        from prsa_cli.agents.trainer import AgentPolicy

        assert self.trainer is not None, "attach() first"
        out: dict[str, float] = {}
        scenarios = self._scenarios()
        for label, env, tasks in scenarios:
            assert isinstance(env.action_space, spaces.Box), "the navigation env's actions are a Box"
            policy = AgentPolicy(self.trainer.agent, env.action_space)
            episodes = run_tasks(env, policy, tasks, seed=0, trajectories=False)
            summary = summary_metrics([e.record for e in episodes])
            for key in EVAL_METRICS:
                out[f"eval/{label}/{key}"] = summary[key]
        self.last_sr = out[f"eval/{scenarios[0][0]}/SR"]
        self.last_eval_step = step
        self.logger.log_metrics(out, step)
        self.logger.set_tags({tags.LAST_EVAL_SR: f"{self.last_sr:.4f}"})
        self.progress.last_sr = self.last_sr

    def upload_model(self, artifact: str) -> None:
        """The policy alone (no replay buffer) as an artifact; ``load_policy`` reads it."""
        from prsa_cli.agents import checkpoint as ckpt

        assert self.trainer is not None, "attach() first"
        folder, name = artifact.rsplit("/", 1)
        with tempfile.TemporaryDirectory(prefix="prsa-model-") as tmp:
            path = ckpt.write_file(Path(tmp) / name, self.trainer.checkpoint_payload(resumable=False))
            writes.log_artifact(self.store, self.run_id, path, folder)

    def close(self) -> None:
        for _, env, _ in self._eval_envs or []:
            env.close()


@contextlib.contextmanager
def stop_on_signals(event: threading.Event) -> Iterator[list[int]]:
    """SIGINT/SIGTERM set ``event`` (the trainer checkpoints and returns) instead of killing the process;
    yields the signals received."""
    received: list[int] = []

    def handler(signum: int, _frame: object) -> None:
        received.append(signum)
        event.set()

    with on_stop_signals(handler):
        yield received
