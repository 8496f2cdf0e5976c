"""How one (configuration, seed) of ``prsa train``, ``prsa resume`` or ``prsa sweep`` ended."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from prsa_cli.tracking.tags import RunStatus

Outcome = Literal[RunStatus.FINISHED, RunStatus.KILLED, RunStatus.FAILED, "skipped"]
"""How a training run ended: MLflow's terminal statuses, or skipped (already trained)."""
SKIPPED: Outcome = "skipped"


@dataclass
class RunResult:
    """What happened to one (configuration, seed)."""

    run_id: str
    configuration: str
    seed: int
    status: Outcome
    steps: int
    last_sr: float | None = None
