"""The paper's metrics by name: what each measures over a set of episodes, its unit and direction.

This is the one list of metric names. Each formula lives in :mod:`prsa_cli.env.metrics`
(eqs. 24-26 and the rates); a new metric gets its formula there and its entry here, and
the spec's ``report.metrics`` vocabulary (``experiments.spec.models.MetricName``) names it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord


@dataclass(frozen=True)
class MetricDef:
    fn: Callable[[Sequence[EpisodeRecord]], float]
    rate: bool  # a fraction, shown in percent
    higher_is_better: bool
    unit: str = ""

    def display(self, value: float) -> float:
        return value * 100.0 if self.rate else value


METRICS: dict[str, MetricDef] = {
    "SR": MetricDef(m.success_rate, True, True, "%"),
    "CR": MetricDef(m.collision_rate, True, False, "%"),
    "LR": MetricDef(m.lost_rate, True, False, "%"),
    "MNR": MetricDef(m.mean_navigation_risk, False, False),
    "MNS": MetricDef(m.mean_navigation_score, False, True),
    "R_Ae": MetricDef(m.mean_average_extrinsic_reward, False, True),
    "MND": MetricDef(m.mean_navigation_distance, False, False, "m"),
    "MNT": MetricDef(m.mean_navigation_time, False, False, "s"),
}
SUMMARY_METRICS = tuple(METRICS)  # the columns of an evaluation's summary, in this order


def metric_value(name: str, records: Sequence[EpisodeRecord]) -> float:
    """Metric ``name`` of ``records`` in display units (rates in %)."""
    definition = METRICS[name]
    return definition.display(definition.fn(records))


def summary_metrics(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """Every metric of ``records`` (rates as fractions), and the number of episodes."""
    out = {name: definition.fn(records) for name, definition in METRICS.items()}
    out["episodes"] = float(len(records))
    return out
