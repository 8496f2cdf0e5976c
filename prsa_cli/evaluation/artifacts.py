"""What one evaluation writes, per scenario and in total: the files tables and figures read.

    records/<env>.json, records/<env>.csv   per-episode records (what tables recompute from)
    trajectories/<env>.json                 start, goal, outcome and the path of each episode
    figures/<env>.png                       the paths drawn
    summary.csv, summary.md                 metrics per env

The summaries are also printed (:func:`rich_summary`). Nothing here knows MLflow: the
tracked evaluation logs the folder these functions fill.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from prsa_cli.env import metrics as m
from prsa_cli.evaluation.episodes import Episode
from prsa_cli.evaluation.metrics import SUMMARY_METRICS
from prsa_cli.evaluation.trajectory_figure import draw_eval_trajectories
from prsa_cli.experiments.spec import Scenario

if TYPE_CHECKING:
    from rich.table import Table as RichTable

    from prsa_cli.simulator.geometry import WorldSpec

ARTIFACT_FOLDERS = ("records", "trajectories", "figures")


def write_scenario(
    out: Path, display: str, seed: int, scenario: Scenario, world: WorldSpec, episodes: Sequence[Episode]
) -> None:
    """One scenario's artifacts: the per-episode records, the trajectories and a figure."""
    records = [e.record for e in episodes]
    safe = artifact_name(scenario.label)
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


def artifact_name(label: str) -> str:
    """A scenario label as the file name of its artifacts (``records/<name>.json``, ...)."""
    return "".join(ch if ch.isalnum() or ch in "-_.@" else "_" for ch in label)


def _fmt(key: str, value: float) -> str:
    if not np.isfinite(value):
        return "n/a"
    if key in ("SR", "CR", "LR"):
        return f"{value * 100:.1f}%"
    if key == "episodes":
        return f"{int(value)}"
    return f"{value:.3f}"


def summary_csv(per_env: dict[str, dict[str, float]], pooled: dict[str, float]) -> str:
    keys = [*SUMMARY_METRICS, "episodes"]
    lines = [",".join(["env", *keys])]
    for label, values in [*per_env.items(), ("all", pooled)]:
        lines.append(",".join([label, *[repr(values[k]) for k in keys]]))
    return "\n".join(lines) + "\n"


def summary_md(config: str, seed: int, per_env: dict[str, dict[str, float]], pooled: dict[str, float]) -> str:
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
