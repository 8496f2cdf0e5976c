"""Figures 7-11 of the paper, drawn only from tracked runs (``prsa figure N --out FILE``).

* Fig. 7: R_Ae (eq. 24) and the total navigation risk per training episode, averaged
  over windows of ``report.window`` (12) consecutive episodes, mean ± std over seeds;
  from the metric histories ``train/R_Ae`` and ``train/total_risk``.
* Fig. 8: trajectories of the evaluation episodes (artifact ``trajectories/<env>.json``),
  one panel per (env, configuration); crosses mark collisions, triangles "lost".
* Fig. 9: success rate of the periodic evaluations during training
  (``eval/<env>/SR``), one panel per env, mean ± std over seeds.
* Figs. 10 and 11: bars of SR and CR (10) and MNR and MNS (11) per scenario and
  method, mean ± std over seeds, recomputed from the per-episode records.
* Fig. 12: the Table 5 missions, one panel per (map, method): the legs of the lowest
  seed coloured by outcome, each manual intervention as a dashed black line.

Which MLflow experiment holds the runs comes from ``./experiments.toml`` (fig7 →
table3, fig8/fig9 → table4, fig11 → fig10, fig12 → table5), as for ``prsa table``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.errors import NotFoundError
from prsa_cli.experiments.tables import (
    METRICS,
    EvalSet,
    Layout,
    collect_eval_sets,
    latest_train_runs,
    resolve_layout,
    row_position,
    table_from_store,
)
from prsa_cli.fileio import atomic_write
from prsa_cli.tracking import runs as tags

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from mlflow.entities import Run

    from prsa_cli.simulator.geometry import WorldSpec
    from prsa_cli.tracking.store import Store


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _open(which: str) -> tuple[Store, Layout]:
    from prsa_cli.tracking.store import Store

    return Store.open(create=False), resolve_layout(which)


def _by_config(runs: Sequence[Run], positions: Mapping[str, int]) -> list[tuple[str, list[Run]]]:
    """Training runs grouped by configuration label, in the spec's order."""
    groups: dict[tuple[int, str], list[Run]] = {}
    for run in runs:
        t = run.data.tags
        key = (row_position(run, positions), t.get(tags.LABEL, t.get(tags.CONFIGURATION, "")))
        groups.setdefault(key, []).append(run)
    return [
        (label, sorted(rs, key=lambda r: int(r.data.tags.get(tags.SEED, "0"))))
        for (_, label), rs in sorted(groups.items())
    ]


def _history(store: Store, run: Run, key: str) -> tuple[np.ndarray, np.ndarray]:
    points = sorted(
        store.client.get_metric_history(run.info.run_id, key), key=lambda p: (p.step, p.timestamp)
    )
    dedup: dict[int, float] = {}
    for p in points:  # a resumed run may log a step twice: the later value wins
        dedup[int(p.step)] = float(p.value)
    steps = np.array(sorted(dedup), dtype=np.float64)
    return steps, np.array([dedup[int(s)] for s in steps], dtype=np.float64)


def _mean_std(series: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Align seeds on their common length; x = the mean of the seeds' x."""
    series = [s for s in series if s[0].size]
    if not series:
        return np.array([]), np.array([]), np.array([])
    n = min(s[0].size for s in series)
    xs = np.stack([s[0][:n] for s in series])
    ys = np.stack([s[1][:n] for s in series])
    std = ys.std(axis=0, ddof=1) if len(series) > 1 else np.zeros(n)
    return xs.mean(axis=0), ys.mean(axis=0), std


def _save(fig: Any, out: Path, rows: Sequence[dict[str, Any]] | None = None, suffix: str = "") -> Path:
    """Write the PNG, and ``rows`` -- the numbers it plots -- as ``<out stem><suffix>.csv`` beside it."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, bbox_inches="tight")
    _plt().close(fig)
    if rows is not None:
        write_rows(out.with_name(f"{out.stem}{suffix}.csv"), rows)
    return out


def write_rows(path: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """``rows`` as CSV (columns in first-seen order; floats as Python writes them)."""
    import csv
    import io

    columns: list[str] = list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, buffer.getvalue())
    return path


def _need(runs: Sequence[Run], layout: Layout) -> None:
    if not runs:
        raise NotFoundError(
            f"no finished training runs in MLflow experiment '{layout.tracking}' for {layout.name}. "
            f"Fix: prsa train experiments.toml --exp {layout.name}"
        )


# =========================================================================== Fig. 7
def draw_figure7(out: Path, which: str = "7") -> Path:
    """Average extrinsic reward and total navigation risk during training (windows of 12 episodes)."""
    store, layout = _open(which)
    runs = latest_train_runs(store, layout.tracking)
    _need(runs, layout)
    window = layout.report.window if layout.report else 12
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    rows: list[dict[str, Any]] = []
    for key, ax, ylabel in (
        ("train/R_Ae", axes[0], "R_Ae (eq. 24)"),
        ("train/total_risk", axes[1], "total navigation risk Σ R_I"),
    ):
        for label, group in _by_config(runs, layout.positions):
            series = []
            for run in group:
                steps, values = _history(store, run, key)
                k = values.size // window
                if k == 0:
                    continue
                series.append(
                    (
                        steps[: k * window].reshape(k, window)[:, -1],
                        values[: k * window].reshape(k, window).mean(axis=1),
                    )
                )
            x, y, s = _mean_std(series)
            if x.size:
                ax.plot(x, y, label=label)
                ax.fill_between(x, y - s, y + s, alpha=0.2)
            rows += [
                {
                    "metric": key,
                    "configuration": label,
                    "window": i,
                    "env_step": float(x[i]),
                    "mean": float(y[i]),
                    "std": float(s[i]),
                    "n_seeds": len(series),
                }
                for i in range(x.size)
            ]
        ax.set_xlabel("env steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8)
    fig.suptitle(
        f"{layout.title}\n(mean ± std over seeds; each point averages {window} episodes)", fontsize=9
    )
    return _save(fig, out, rows)


# =========================================================================== Fig. 8
def draw_world(ax: Axes, world: WorldSpec) -> None:
    """Static obstacles and walls of ``world`` as matplotlib patches."""
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Polygon as PolygonPatch

    from prsa_cli.simulator.geometry import Circle, Segment, shape_vertices

    for shape in world.static_shapes():
        if isinstance(shape, Circle):
            ax.add_patch(CirclePatch(shape.center, shape.radius, color="0.45"))
        elif isinstance(shape, Segment):
            ax.plot([shape.a[0], shape.b[0]], [shape.a[1], shape.b[1]], color="0.1", lw=1.5)
        else:
            ax.add_patch(PolygonPatch(list(shape_vertices(shape)), closed=True, color="0.45"))
    for obstacle in world.dynamic:
        c = obstacle.shape.center
        ax.plot([c[0]], [c[1]], marker="s", color="tab:orange", ms=5)
    x0, y0, x1, y1 = world.bounds
    ax.set_xlim(x0 - 0.3, x1 + 0.3)
    ax.set_ylim(y0 - 0.3, y1 + 0.3)
    ax.set_aspect("equal")


def draw_trajectories(
    ax: Axes, world: WorldSpec, episodes: Sequence[dict[str, Any]], max_episodes: int
) -> None:
    draw_world(ax, world)
    colors = {"success": "tab:blue", "collision": "tab:red", "lost": "tab:purple"}
    for ep in [e for e in episodes if e.get("repeat", 0) == 0][:max_episodes]:
        xy = np.asarray(ep["xy"], dtype=np.float64)
        if xy.size == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], color=colors.get(ep["outcome"], "k"), lw=0.8, alpha=0.8)
        ax.plot([ep["goal"][0]], [ep["goal"][1]], marker="*", color="tab:green", ms=6)
        if ep["outcome"] == "collision":
            ax.plot([xy[-1, 0]], [xy[-1, 1]], marker="x", color="tab:red", ms=7, mew=2)
        elif ep["outcome"] == "lost":
            ax.plot([xy[-1, 0]], [xy[-1, 1]], marker="^", color="tab:purple", ms=6)


def _panel_grid(
    which: str, size: float
) -> tuple[Store, Layout, list[EvalSet], list[str], list[str], Any, Any]:
    """The evaluated record sets of figure ``which`` and a grid of ``size``-inch panels, one per
    (env, configuration), rows in the spec's env order."""
    store, layout = _open(which)
    sets, _ = collect_eval_sets(store, layout.tracking, layout.positions)
    if not sets:
        raise NotFoundError(
            f"no evaluated runs in MLflow experiment '{layout.tracking}'. Fix: prsa eval --exp "
            f"{layout.tracking}"
        )
    envs = list(dict.fromkeys(s.env for s in sets))
    configs = list(dict.fromkeys(s.label for s in sets))
    fig, axes = _plt().subplots(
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
    _save(fig, out, summary)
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
    run = store.client.get_run(eval_run)
    path = store.fetch_artifact(run, f"trajectories/{_safe(env)}.json")
    return None if path is None else dict(json.loads(path.read_text()))


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_.@" else "_" for ch in name)


# =========================================================================== Fig. 9
RETURN_WINDOW = 20  # [episodes] moving average of the training return in Fig. 9's last panel


def _moving_return(store: Store, run: Run) -> tuple[np.ndarray, np.ndarray]:
    """The episode return against the env step it ended at, averaged over RETURN_WINDOW episodes."""
    x, y = _history(store, run, "charts/episodic_return")
    if y.size < RETURN_WINDOW:
        return x, y
    kernel = np.ones(RETURN_WINDOW) / RETURN_WINDOW
    return x[RETURN_WINDOW - 1 :], np.convolve(y, kernel, mode="valid")


def _plot_seeds(
    ax: Any,
    seeds: Sequence[tuple[np.ndarray, np.ndarray]],
    aggregate: tuple[np.ndarray, ...],
    color: str,
    scale: float,
    label: str | None,
) -> None:
    """Each seed as a thin line, then the aggregate (x, mean, std) as a bold line and band."""
    for x, y in seeds:
        ax.plot(x, scale * y, color=color, lw=0.7, alpha=0.45)
    x, y, sd = aggregate
    if x.size:
        ax.plot(x, scale * y, color=color, lw=1.8, label=label)
        ax.fill_between(x, scale * (y - sd), scale * (y + sd), color=color, alpha=0.15)


def _on_grid(series: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 100) -> tuple[np.ndarray, ...]:
    """Seeds interpolated on a common step grid up to the shortest seed: (x, mean, std)."""
    series = [s for s in series if s[0].size > 1]
    if not series:
        return np.array([]), np.array([]), np.array([])
    grid = np.linspace(max(s[0][0] for s in series), min(s[0][-1] for s in series), points)
    ys = np.stack([np.interp(grid, x, y) for x, y in series])
    std = ys.std(axis=0, ddof=1) if len(series) > 1 else np.zeros(points)
    return grid, ys.mean(axis=0), std


def draw_figure9(out: Path, which: str = "9") -> Path:
    """Success rate of the periodic evaluations during training, per env (mean ± std over
    seeds, each seed as a thin line), and a last panel with the training episode return."""
    store, layout = _open(which)
    runs = latest_train_runs(store, layout.tracking)
    _need(runs, layout)
    envs: list[str] = []
    for run in runs:
        for key in run.data.metrics:
            if key.startswith("eval/") and key.endswith("/SR"):
                env = key[len("eval/") : -len("/SR")]
                if env not in envs:
                    envs.append(env)
    if not envs:
        raise NotFoundError(f"the runs of '{layout.tracking}' logged no periodic evaluation (eval/<env>/SR).")
    order = ["train", "senv0", "senv1", "senv2", "senv3"]
    envs.sort(key=lambda e: (order.index(e) if e in order else len(order), e))
    plt = _plt()
    n = len(envs) + 1
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.4), squeeze=False)
    groups = _by_config(runs, layout.positions)
    colors = [f"C{i}" for i in range(len(groups))]
    rows: list[dict[str, Any]] = []
    for ax, env in zip(axes[0], envs, strict=False):
        for color, (label, group) in zip(colors, groups, strict=True):
            seeds = [_history(store, r, f"eval/{env}/SR") for r in group]
            aggregate = _mean_std(seeds)
            _plot_seeds(ax, seeds, aggregate, color, 100.0, f"{label} ({len(group)} seeds)")
            x, y, sd = aggregate
            rows += [
                {
                    "configuration": label,
                    "env": env,
                    "env_step": float(x[i]),
                    "SR_mean_%": 100.0 * float(y[i]),
                    "SR_std_%": 100.0 * float(sd[i]),
                    "n_seeds": len(seeds),
                }
                for i in range(x.size)
            ]
        ax.set_title(env)
        ax.set_xlabel("env steps")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate (%)")
    ret_ax = axes[0][-1]
    for color, (_label, group) in zip(colors, groups, strict=True):
        seeds = [_moving_return(store, r) for r in group]
        _plot_seeds(ret_ax, seeds, _on_grid(seeds), color, 1.0, None)
    ret_ax.set_title(f"training return ({RETURN_WINDOW}-episode mean)")
    ret_ax.set_xlabel("env steps")
    ret_ax.grid(alpha=0.3)
    if axes[0][0].get_legend_handles_labels()[0]:
        axes[0][0].legend(fontsize=8)
    fig.suptitle(
        f"{layout.title}\n(thin: each seed; bold and band: mean ± std over seeds)", fontsize=9, y=1.06
    )
    return _save(fig, out, rows)


# =========================================================================== Figs. 10 and 11
def _bars(out: Path, which: str, default_metrics: Sequence[str]) -> Path:
    store, layout = _open(which)
    metrics = list(layout.report.metrics) if layout.report else list(default_metrics)
    table = table_from_store(store, layout, metrics=metrics)
    rows: list[dict[str, Any]] = []
    envs = list(dict.fromkeys(r.env for r in table.rows))
    configs = list(dict.fromkeys(r.configuration for r in table.rows))
    plt = _plt()
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 3.8), squeeze=False)
    width = 0.8 / max(len(configs), 1)
    for ax, metric in zip(axes[0], metrics, strict=True):
        for j, label in enumerate(configs):
            means, stds = [], []
            for env in envs:
                row = next((r for r in table.rows if r.configuration == label and r.env == env), None)
                cell = row.cells[metric] if row else None
                means.append(cell.mean if cell and math.isfinite(cell.mean) else np.nan)
                stds.append(cell.std if cell and math.isfinite(cell.std) else 0.0)
                if cell is not None:
                    rows.append(
                        {
                            "configuration": label,
                            "env": env,
                            "metric": metric,
                            "mean": cell.mean,
                            "std": cell.std,
                            "iqm": cell.iqm,
                            "ci_low": cell.ci_low,
                            "ci_high": cell.ci_high,
                            "n_seeds": cell.n,
                            "per_seed": json.dumps(list(cell.per_seed)),
                        }
                    )
            xs = np.arange(len(envs)) + (j - (len(configs) - 1) / 2) * width
            ax.bar(xs, means, width, yerr=stds, capsize=2, label=label)
        unit = METRICS[metric].unit
        ax.set_ylabel(f"{metric} ({unit})" if unit else metric)
        ax.set_xticks(np.arange(len(envs)), envs)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{layout.title}\n(mean ± std over seeds, from the per-episode records)", fontsize=9)
    return _save(fig, out, rows)


def draw_figure10(out: Path, which: str = "10") -> Path:
    """SR and CR per scenario (S, D1, D2) and method."""
    return _bars(out, which, ("SR", "CR"))


def draw_figure11(out: Path, which: str = "11") -> Path:
    """MNR and MNS per scenario (S, D1, D2) and method."""
    return _bars(out, which, ("MNR", "MNS"))


def draw_eval_trajectories(
    out: Path, world: WorldSpec, episodes: Sequence[dict[str, Any]], title: str
) -> Path:
    """One evaluation's trajectories (logged by ``prsa eval`` as ``figures/<env>.png``)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 5))
    draw_trajectories(ax, world, episodes, max_episodes=len(episodes))
    ax.set_title(title, fontsize=8)
    return _save(fig, out)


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
    return _save(fig, out, rows)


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
    colors = {"success": "tab:blue", "collision": "tab:red", "lost": "tab:purple"}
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
