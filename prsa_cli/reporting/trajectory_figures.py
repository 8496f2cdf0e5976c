"""The paper's trajectory figures, drawn only from tracked runs (``prsa figure 8|12 --out FILE``).

* Fig. 8: trajectories of the evaluation episodes (artifact ``trajectories/<env>.json``),
  one panel per (env, configuration); crosses mark collisions, triangles "lost".
* Fig. 12: the Table 5 missions, one panel per (map, method): the legs of the lowest
  seed coloured by outcome, each manual intervention as a dashed black line.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.errors import NotFoundError
from prsa_cli.evaluation.artifacts import artifact_name
from prsa_cli.evaluation.trajectory_figure import (
    OUTCOME_COLORS,
    draw_trajectories,
    draw_world,
    pyplot,
    save_figure,
    write_rows,
)
from prsa_cli.reporting.eval_sets import EvalSet, collect_eval_sets
from prsa_cli.reporting.figures import open_layout
from prsa_cli.reporting.provenance import of_sets
from prsa_cli.reporting.tables import Layout
from prsa_cli.tracking import runs

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from prsa_cli.simulator.geometry import WorldSpec
    from prsa_cli.tracking.store import Store


# =========================================================================== Fig. 8
def _panel_grid(
    which: str, size: float
) -> tuple[Store, Layout, list[EvalSet], list[str], list[str], Any, Any]:
    """The evaluated record sets of figure ``which`` and a grid of ``size``-inch panels, one per
    (env, configuration), rows in the spec's env order."""
    store, layout = open_layout(which)
    sets, _ = collect_eval_sets(store, layout.tracking, layout.positions)
    if not sets:
        raise NotFoundError(
            f"no evaluated runs in MLflow experiment '{layout.tracking}'. Fix: prsa eval --exp "
            f"{layout.tracking}"
        )
    envs = list(dict.fromkeys(s.env for s in sets))
    configs = list(dict.fromkeys(s.label for s in sets))
    fig, axes = pyplot().subplots(
        len(envs), len(configs), figsize=(size * len(configs), size * len(envs)), squeeze=False
    )
    return store, layout, sets, envs, configs, fig, axes


def draw_figure8(out: Path, which: str = "8", max_episodes: int = 10) -> Path:
    """Trajectories per (env, configuration): the first ``max_episodes`` tasks of the lowest
    seed as paths, and where every episode of every seed ended in failure (small markers),
    so that the places where a policy collides or stalls stand out.

    Writes ``<out>.csv`` (outcomes per panel and seed) and ``<out>-failures.csv`` (the end
    point of each failed episode).
    """
    store, layout, sets, envs, configs, fig, axes = _panel_grid(which, 3.2)
    summary: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    for i, env in enumerate(envs):
        for j, label in enumerate(configs):
            mine = sorted((s for s in sets if s.env == env and s.label == label), key=lambda s: s.seed)
            _figure8_panel(axes[i][j], store, mine, max_episodes, summary, failures)
    fig.suptitle(
        f"{layout.title}\nblue: success, x: collision, ▲: lost (large: the paths drawn; small: every "
        f"failure of every seed); first {max_episodes} tasks drawn",
        fontsize=9,
    )
    save_figure(fig, out, summary, note=of_sets(store, sets).text())
    write_rows(out.with_name(f"{out.stem}-failures.csv"), failures)
    return out


def _figure8_panel(
    ax: Axes,
    store: Store,
    mine: Sequence[EvalSet],
    max_episodes: int,
    summary: list[dict[str, Any]],
    failures: list[dict[str, Any]],
) -> None:
    """One (env, configuration) panel of Fig. 8; appends its rows to ``summary`` and ``failures``."""
    from prsa_cli.simulator.catalog import load_world

    logged = [
        (chosen, data) for chosen in mine if (data := _trajectories(store, chosen.eval_run, chosen.env))
    ]
    if not logged:
        ax.axis("off")
        return
    first, data = logged[0]
    env, label = first.env, first.label
    draw_trajectories(ax, load_world(data["world"]), data["episodes"], max_episodes)
    n_fail = 0
    for chosen, seed_data in logged:
        episodes = seed_data["episodes"]
        outcomes = [e["outcome"] for e in episodes]
        counts = {o: outcomes.count(o) for o in ("success", "collision", "lost")}
        summary.append(
            {"env": env, "configuration": label, "seed": chosen.seed, "episodes": len(episodes), **counts}
        )
        for ep in episodes:
            if ep["outcome"] == "success" or not ep["xy"]:
                continue
            n_fail += 1
            x, y = ep["xy"][-1]
            failures.append(
                {
                    "env": env,
                    "configuration": label,
                    "seed": chosen.seed,
                    "task_id": ep["task_id"],
                    "repeat": ep.get("repeat", 0),
                    "outcome": ep["outcome"],
                    "x": x,
                    "y": y,
                }
            )
            marker, color = ("x", "tab:red") if ep["outcome"] == "collision" else ("^", "tab:purple")
            ax.plot([x], [y], marker=marker, color=color, ms=3, alpha=0.5, ls="none")
    ax.set_title(f"{label} — {env}\npaths: seed {first.seed}; {n_fail} failures, all seeds", fontsize=7)
    ax.tick_params(labelsize=6)


def _trajectories(store: Store, eval_run: str, env: str) -> dict[str, Any] | None:
    run = runs.get_run(store, eval_run)
    path = store.fetch_artifact(run, f"trajectories/{artifact_name(env)}.json")
    return None if path is None else dict(json.loads(path.read_text()))


# =========================================================================== Fig. 12
MISSION_MARGIN = 1.5  # [m] shown around a mission's waypoints (a real map is far larger than the route)


def draw_figure12(out: Path, which: str = "12") -> Path:
    """The missions of Table 5, one panel per (map, method): the legs of the lowest seed
    (blue: reached, red: collided, purple: out of time), the manual intervention after each
    failed leg as a dashed black line to the waypoint, the waypoints numbered in order.

    Writes ``<out>.csv``: every leg of every seed (outcome, path length, time).
    """
    store, layout, sets, envs, configs, fig, axes = _panel_grid(which, 3.0)
    rows: list[dict[str, Any]] = []
    for i, env in enumerate(envs):
        for j, label in enumerate(configs):
            mine = sorted((s for s in sets if s.env == env and s.label == label), key=lambda s: s.seed)
            _mission_panel(axes[i][j], store, layout, mine, rows)
    fig.suptitle(
        f"{layout.title}\nlegs of the lowest seed: blue reached, red collision, purple out of time; "
        "dashed black: manual intervention",
        fontsize=8,
    )
    return save_figure(fig, out, rows, note=of_sets(store, sets).text())


def _mission_panel(
    ax: Axes, store: Store, layout: Layout, mine: Sequence[EvalSet], rows: list[dict[str, Any]]
) -> None:
    logged = [(s, data) for s in mine if (data := _trajectories(store, s.eval_run, s.env))]
    if not logged:
        ax.axis("off")
        return
    first, data = logged[0]
    legs = [e for e in data["episodes"] if e.get("repeat", 0) == 0]
    draw_world(ax, scenario_world(layout.name, first.env, data["world"]))
    colors = OUTCOME_COLORS
    for leg in legs:
        xy = np.asarray(leg["xy"], dtype=np.float64)
        if xy.size == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], color=colors.get(leg["outcome"], "k"), lw=1.0)
        if leg["outcome"] != "success":
            ax.plot([xy[-1, 0], leg["goal"][0]], [xy[-1, 1], leg["goal"][1]], "k--", lw=0.9)
    points = [legs[0]["start"][:2]] + [leg["goal"] for leg in legs] if legs else []
    seen: list[tuple[float, float]] = []
    for k, (x, y) in enumerate(points):
        if any(math.dist((x, y), p) < 1e-6 for p in seen):
            continue  # a waypoint visited again (the way back) keeps its first number
        seen.append((x, y))
        ax.plot([x], [y], marker="o", color="tab:green", ms=4)
        ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=6)
    shown = [*seen, *(tuple(p) for leg in legs for p in leg["xy"])]
    if shown:  # the route and where the robot went, not the whole map
        xs, ys = [p[0] for p in shown], [p[1] for p in shown]
        ax.set_xlim(min(xs) - MISSION_MARGIN, max(xs) + MISSION_MARGIN)
        ax.set_ylim(min(ys) - MISSION_MARGIN, max(ys) + MISSION_MARGIN)
    reached = sum(leg["outcome"] == "success" for leg in legs)
    ax.set_title(f"{first.label} — {first.env}, seed {first.seed}: {reached}/{len(legs)} legs", fontsize=7)
    ax.tick_params(labelsize=6)
    for chosen, seed_data in logged:
        # records and trajectories are written from the same episode list, in the same order
        for leg, record in zip(seed_data["episodes"], chosen.records, strict=False):
            rows.append(
                {
                    "env": chosen.env,
                    "configuration": chosen.label,
                    "seed": chosen.seed,
                    "repeat": leg.get("repeat", 0),
                    "leg": leg["task_id"],
                    "goal_x": leg["goal"][0],
                    "goal_y": leg["goal"][1],
                    "outcome": leg["outcome"],
                    "path_m": record.path_length,
                    "time_s": record.time,
                    "intervention": leg["outcome"] != "success",
                }
            )


def scenario_world(experiment: str, label: str, logged_ref: str) -> WorldSpec:
    """The world of scenario ``label``: from ./experiments.toml when it declares the experiment
    (its paths are relative to the file, so this works from any clone), else the logged path."""
    from prsa_cli.errors import InputError
    from prsa_cli.experiments.spec import experiment_names, load_experiment
    from prsa_cli.simulator.catalog import load_world

    spec_file = Path("experiments.toml")
    if spec_file.is_file() and experiment in experiment_names(spec_file):
        spec = load_experiment(spec_file, experiment, check_files=False)
        for scenario in spec.configurations[0].evaluation.envs:
            if scenario.label == label:
                try:
                    return load_world(scenario.world.ref)
                except InputError:
                    break
    try:
        return load_world(logged_ref)
    except InputError:
        raise NotFoundError(
            f"the world of scenario '{label}' ({logged_ref}) is not on this machine. Fix: run from the "
            "repository root, whose experiments.toml declares the experiment, so that its map paths resolve."
        ) from None
