"""Typed records of prsa's MLflow runs: what the rest of prsa reads instead of MLflow entities.

A record is a frozen snapshot of one run, taken when it was queried. Its typed fields name
the prsa tags (seed, configuration, spec hash, commit, ...); :attr:`RunRecord.tags` keeps
every tag for the few readers that need one without a field. Only ``prsa_cli/tracking/``
builds records, from MLflow's ``Run`` (:func:`record_of`).

"Complete" has one meaning, :attr:`TrainRun.complete`: FINISHED with its final policy
logged (``model/final.pt``, uploaded last), or FINISHED and evaluation-only (a planner,
which has no policy). Training skips complete runs, and tables and evaluations read only
complete runs.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from prsa_cli.tracking import tags as t
from prsa_cli.tracking.tags import Mode, RunStatus, RunType

if TYPE_CHECKING:
    from mlflow.entities import Run


@dataclass(frozen=True)
class RunRecord:
    """One prsa run: its MLflow identity, lifecycle and tags."""

    run_id: str
    experiment_id: str
    status: RunStatus  # MLflow's status (never STALE: see ``runs.display_status``)
    start_ms: int  # [ms] since the epoch, as MLflow records it
    end_ms: int | None  # [ms] since the epoch; None while it runs
    artifact_uri: str
    tags: Mapping[str, str]
    metrics: Mapping[str, float]  # the latest value of each metric

    # ---- typed views of the prsa tags
    @property
    def run_type(self) -> str:
        return self.tags.get(t.RUN_TYPE, "")

    @property
    def experiment(self) -> str:
        return self.tags.get(t.EXPERIMENT, "")

    @property
    def configuration(self) -> str:
        return self.tags.get(t.CONFIGURATION, "")

    @property
    def label(self) -> str:
        """The configuration's display label (tables, figures)."""
        return self.tags.get(t.LABEL, self.configuration)

    @property
    def seed_text(self) -> str:
        return self.tags.get(t.SEED, "")

    @property
    def seed(self) -> int:
        text = self.seed_text
        return int(text) if text.lstrip("-").isdigit() else 0

    @property
    def spec_hash(self) -> str:
        return self.tags.get(t.SPEC_HASH, "")

    @property
    def config_index(self) -> int:
        text = self.tags.get(t.CONFIG_INDEX, "0")
        return int(text) if text.isdigit() else 0

    @property
    def parent(self) -> str | None:
        return self.tags.get(t.PARENT)

    @property
    def mode(self) -> str:
        return self.tags.get(t.MODE, "")

    @property
    def git_commit(self) -> str:
        return self.tags.get(t.GIT_COMMIT, "")

    @property
    def git_dirty(self) -> bool | None:
        text = self.tags.get(t.GIT_DIRTY)
        return None if text not in ("true", "false") else text == "true"

    @property
    def eval_variant(self) -> str:
        """The deployment of an evaluation (``shield``, ``guide``, ``guide+shield``), or ''."""
        return self.tags.get(t.EVAL_VARIANT, "")

    @property
    def host(self) -> str:
        return self.tags.get(t.HOST, "")

    @property
    def pid(self) -> str:
        return self.tags.get(t.PID, "")

    @property
    def started_s(self) -> float:
        """[s] since the epoch."""
        return self.start_ms / 1000.0

    @property
    def ended_s(self) -> float | None:
        """[s] since the epoch; None while it runs."""
        return None if self.end_ms is None else self.end_ms / 1000.0

    @property
    def duration_s(self) -> float | None:
        """[s] end − start of a terminated run; None while it runs."""
        return None if self.end_ms is None else (self.end_ms - self.start_ms) / 1000.0

    @property
    def finished(self) -> bool:
        return self.status == RunStatus.FINISHED


@dataclass(frozen=True)
class TrainRun(RunRecord):
    """A seed's training run (``prsa.run_type = train``)."""

    complete: bool = False  # FINISHED with model/final.pt, or FINISHED and evaluation-only

    @property
    def step(self) -> int:
        """Env steps done, as the run last recorded them."""
        text = self.tags.get(t.STEP, "0")
        return int(text) if text.isdigit() else 0

    @property
    def last_sr(self) -> float | None:
        """SR of the latest periodic evaluation."""
        text = self.tags.get(t.LAST_EVAL_SR)
        return float(text) if text else None

    @property
    def resumes(self) -> int:
        text = self.tags.get(t.RESUMES, "0")
        return int(text) if text.isdigit() else 0

    @property
    def evaluation_only(self) -> bool:
        return self.mode == Mode.EVALUATION_ONLY

    @property
    def reused(self) -> bool:
        return self.mode == Mode.REUSED

    @property
    def report_json(self) -> str | None:
        """The experiment's report spec, as JSON."""
        return self.tags.get(t.REPORT)

    @property
    def eval_env_labels(self) -> list[str] | None:
        """The evaluation scenarios its spec declares, in order (None if not recorded)."""
        text = self.tags.get(t.EVAL_ENVS)
        return None if not text else [str(x) for x in json.loads(text)]

    @property
    def origin(self) -> str:
        """Its id where it was first recorded (an imported run keeps its original id here)."""
        return self.tags.get(t.BUNDLE_ORIGIN, self.run_id)


@dataclass(frozen=True)
class EvalRun(RunRecord):
    """An evaluation of a training run (``prsa.run_type = eval``), its child."""

    @property
    def source_run(self) -> str:
        return self.tags.get(t.SOURCE_RUN, "")

    @property
    def env_labels(self) -> list[str]:
        return [str(x) for x in json.loads(self.tags.get(t.ENVS, "[]"))]


@dataclass(frozen=True)
class ConfigRun(RunRecord):
    """A configuration's parent run (``prsa.run_type = config``)."""


def _fields(run: Run) -> dict[str, Any]:
    info = run.info
    return {
        "run_id": str(info.run_id),
        "experiment_id": str(info.experiment_id),
        "status": RunStatus(str(info.status)),
        "start_ms": int(info.start_time or 0),
        "end_ms": int(info.end_time) if info.end_time else None,
        "artifact_uri": str(info.artifact_uri or ""),
        "tags": dict(run.data.tags),
        "metrics": dict(run.data.metrics),
    }


def record_of(run: Run, *, complete: bool = False) -> RunRecord:
    """The record of an MLflow run: a TrainRun, EvalRun or ConfigRun by its run type."""
    fields = _fields(run)
    kind = fields["tags"].get(t.RUN_TYPE)
    if kind == RunType.TRAIN:
        return TrainRun(**fields, complete=complete)
    if kind == RunType.EVAL:
        return EvalRun(**fields)
    if kind == RunType.CONFIG:
        return ConfigRun(**fields)
    return RunRecord(**fields)
