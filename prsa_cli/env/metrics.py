"""The paper's evaluation metrics as pure functions over episode records (eqs. 24–26).

Definitions (docs/env.md repeats them):

* SR, CR, LR: the fraction of episodes (in [0, 1]) whose outcome is success,
  collision or lost (T_max reached).
* R_I, eq. (25): per step, 100 on a collision, 0 when d_o >= D_risk, else
  (d_o − D_risk)/(D_coll − D_risk), which rises from 0 at D_risk to 1 at D_coll.
* Total navigation risk of an episode: Σ_t R_I over its steps (``risk_total``).
* MNR: the mean over episodes of the per-episode mean risk, (1/N) Σ_e risk_total_e / steps_e.
  Every episode weighs the same, whatever its length. :func:`mean_step_risk` is the
  per-step mean over all steps pooled, Σ_e risk_total_e / Σ_e steps_e.
* S, eq. (26): 1 − P/(T_max·v_max) on success, else −1, with P the path length the
  robot travelled (Σ ‖p_t − p_{t−1}‖) and T_max·v_max the farthest it can travel in
  an episode, T_max in seconds (T_max steps × dt). MNS is the mean of S over all
  episodes, failures included.
* R_Ae, eq. (24): the mean extrinsic reward per step of one episode; over a set of
  episodes, the mean of the per-episode values.
* MND, MNT: mean path length [m] and mean duration [s] of the successful episodes.

An empty set, or MND/MNT without a success, gives NaN.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from prsa_cli.errors import input_error
from prsa_cli.simulator.simulator import D_COLL

__all__ = ["D_COLL", "D_RISK", "EpisodeRecord", "FailureKind", "MetricSummary", "failure_kind", "summarize"]

D_RISK = 0.6  # [m] default risk distance of eq. (25), the same as R1's D_risk

EpisodeOutcome = Literal["success", "collision", "lost"]
# Why an episode failed: "collision"; "time-out" (T_max reached while still trying); "give-up"
# (a planner stopped for good, MoveBase's "no path"); "oscillation" (it gave up because it had not
# moved for its oscillation timeout). None on success, and on records written before the field.
FailureKind = Literal["time-out", "give-up", "collision", "oscillation"]


class EpisodeRecord(BaseModel):
    """One finished episode: task, outcome, length, path, time, risk, reward and score."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    world: str = Field(description="world name or file the episode ran in")
    task_id: int | None = Field(None, description="index of a fixed evaluation task, None if sampled")
    start_x: float = Field(description="[m] start position x")
    start_y: float = Field(description="[m] start position y")
    start_theta: float = Field(description="[rad] start heading")
    goal_x: float = Field(description="[m] goal position x")
    goal_y: float = Field(description="[m] goal position y")
    outcome: EpisodeOutcome
    steps: int = Field(ge=0, description="number of env steps")
    path_length: float = Field(ge=0.0, description="[m] P: distance travelled, Σ ‖p_t − p_{t−1}‖")
    time: float = Field(ge=0.0, description="[s] simulated duration, steps × dt")
    risk_total: float = Field(ge=0.0, description="total navigation risk Σ_t R_I, eq. (25)")
    return_ex: float = Field(description="Σ_t extrinsic reward r^ex_t")
    score: float = Field(description="S of eq. (26)")
    failure: FailureKind | None = Field(
        None, description="why it failed (None on success or in records older than the field)"
    )

    @property
    def risk_mean(self) -> float:
        """Per-step mean risk index of this episode (0 for an episode of no steps)."""
        return self.risk_total / self.steps if self.steps else 0.0

    @property
    def reward_mean(self) -> float:
        """R_Ae of eq. (24) for this episode (0 for an episode of no steps)."""
        return self.return_ex / self.steps if self.steps else 0.0


def failure_kind(outcome: EpisodeOutcome, gave_up: bool, oscillated: bool = False) -> FailureKind | None:
    """The failure kind of an episode: None on success, "collision" whatever came before it, else
    "oscillation" / "give-up" when the policy gave up (for not moving / otherwise), else "time-out"."""
    if outcome == "success":
        return None
    if outcome == "collision":
        return "collision"
    if gave_up:
        return "oscillation" if oscillated else "give-up"
    return "time-out"


# ------------------------------------------------------------------- per-step metrics


def risk_index(d_o: float, collided: bool, d_risk: float = D_RISK, d_coll: float = D_COLL) -> float:
    """R_I of eq. (25) for one step: 100 on collision, 0 at d_o >= D_risk, else linear to 1 at D_coll."""
    if collided:
        return 100.0
    if d_o >= d_risk:
        return 0.0
    return (d_o - d_risk) / (d_coll - d_risk)  # eq. (25)


def total_risk(risk_indices: Iterable[float]) -> float:
    """Total navigation risk of one episode: the sum of its per-step R_I."""
    return math.fsum(risk_indices)


def average_extrinsic_reward(rewards: Sequence[float]) -> float:
    """R_Ae of eq. (24): (1/N_s) Σ_j r^ex_j over one episode's steps (NaN for none)."""
    return math.fsum(rewards) / len(rewards) if rewards else math.nan


def navigation_score(outcome: str, path_length: float, t_max: float, v_max: float) -> float:
    """S of eq. (26): 1 − P/(T_max·v_max) on success, else −1.

    Args:
        outcome: the episode's outcome; only ``"success"`` scores above −1.
        path_length: P, the distance travelled [m].
        t_max: T_max as a duration [s] (steps × dt), so that T_max·v_max is a distance.
        v_max: the maximum linear speed [m/s].
    """
    if outcome != "success":
        return -1.0
    return 1.0 - path_length / (t_max * v_max)  # eq. (26)


# ---------------------------------------------------------------- per-set metrics


def _mean(values: Sequence[float]) -> float:
    return math.fsum(values) / len(values) if values else math.nan


def _rate(records: Sequence[EpisodeRecord], outcome: EpisodeOutcome) -> float:
    return _mean([1.0 if r.outcome == outcome else 0.0 for r in records])


def success_rate(records: Sequence[EpisodeRecord]) -> float:
    """SR: fraction of episodes that reached the goal."""
    return _rate(records, "success")


def collision_rate(records: Sequence[EpisodeRecord]) -> float:
    """CR: fraction of episodes that ended in a collision."""
    return _rate(records, "collision")


def lost_rate(records: Sequence[EpisodeRecord]) -> float:
    """LR: fraction of episodes that hit T_max (truncated)."""
    return _rate(records, "lost")


def mean_navigation_risk(records: Sequence[EpisodeRecord]) -> float:
    """MNR: mean over episodes of the per-episode mean R_I, (1/N) Σ_e risk_total_e / steps_e."""
    return _mean([r.risk_mean for r in records])


def mean_step_risk(records: Sequence[EpisodeRecord]) -> float:
    """Per-step mean R_I over all steps of all episodes pooled, Σ risk_total / Σ steps."""
    steps = sum(r.steps for r in records)
    return math.fsum(r.risk_total for r in records) / steps if steps else math.nan


def mean_total_risk(records: Sequence[EpisodeRecord]) -> float:
    """Mean over episodes of the total navigation risk Σ_t R_I."""
    return _mean([r.risk_total for r in records])


def mean_navigation_score(records: Sequence[EpisodeRecord]) -> float:
    """MNS: mean of S (eq. 26) over all episodes, failures (S = −1) included."""
    return _mean([r.score for r in records])


def mean_average_extrinsic_reward(records: Sequence[EpisodeRecord]) -> float:
    """Mean over episodes of R_Ae (eq. 24)."""
    return _mean([r.reward_mean for r in records])


def mean_navigation_distance(records: Sequence[EpisodeRecord]) -> float:
    """MND: mean path length [m] of the successful episodes (NaN without a success)."""
    return _mean([r.path_length for r in records if r.outcome == "success"])


def mean_navigation_time(records: Sequence[EpisodeRecord]) -> float:
    """MNT: mean duration [s] of the successful episodes (NaN without a success)."""
    return _mean([r.time for r in records if r.outcome == "success"])


class MetricSummary(BaseModel):
    """Every metric of a set of episodes, for tables and MLflow (keys are column names)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    episodes: int
    sr: float
    cr: float
    lr: float
    mnr: float
    mean_step_risk: float
    mean_total_risk: float
    mns: float
    r_ae: float
    mnd: float
    mnt: float


def summarize(records: Sequence[EpisodeRecord]) -> MetricSummary:
    """All metrics of ``records`` at once."""
    return MetricSummary(
        episodes=len(records),
        sr=success_rate(records),
        cr=collision_rate(records),
        lr=lost_rate(records),
        mnr=mean_navigation_risk(records),
        mean_step_risk=mean_step_risk(records),
        mean_total_risk=mean_total_risk(records),
        mns=mean_navigation_score(records),
        r_ae=mean_average_extrinsic_reward(records),
        mnd=mean_navigation_distance(records),
        mnt=mean_navigation_time(records),
    )


# ------------------------------------------------------------------- serialisation

FIELDS: tuple[str, ...] = tuple(EpisodeRecord.model_fields)


def write_records_csv(records: Iterable[EpisodeRecord], path: Path) -> Path:
    """Write ``records`` as CSV with a header of :data:`FIELDS`; ``None`` is an empty cell."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        for record in records:
            # str(float) round-trips exactly in Python 3, so the CSV loses nothing.
            writer.writerow({k: "" if v is None else v for k, v in record.model_dump().items()})
    return path


def read_records_csv(path: Path) -> list[EpisodeRecord]:
    """Read records written by :func:`write_records_csv` (``InputError`` on a bad file)."""
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        return [
            _parse(path, i, {k: (None if v == "" else v) for k, v in row.items()})
            for i, row in enumerate(reader)
        ]


def write_records_json(records: Iterable[EpisodeRecord], path: Path) -> Path:
    """Write ``records`` as a JSON list of objects."""
    path.write_text(json.dumps([r.model_dump() for r in records], indent=1) + "\n", encoding="utf-8")
    return path


def read_records_json(path: Path) -> list[EpisodeRecord]:
    """Read records written by :func:`write_records_json` (``InputError`` on a bad file)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise input_error(path, None, f"not valid JSON ({exc})", "write it with write_records_json") from None
    if not isinstance(data, list):
        raise input_error(path, None, "expected a JSON list of episode records", None)
    return [_parse(path, i, row) for i, row in enumerate(data)]


def _parse(path: Path, index: int, row: Any) -> EpisodeRecord:
    try:
        return EpisodeRecord.model_validate(row)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        raise input_error(
            path, field, f"episode {index}: {err['msg']}", f"the fields are {', '.join(FIELDS)}"
        ) from None
