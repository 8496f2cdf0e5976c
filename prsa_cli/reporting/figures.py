"""Figures 7, 9, 10 and 11 of the paper, drawn only from tracked runs (``prsa figure N --out FILE``).

* Fig. 7: R_Ae (eq. 24) and the total navigation risk per training episode, averaged
  over windows of ``report.window`` (12) consecutive episodes, mean ± std over seeds;
  from the metric histories ``train/R_Ae`` and ``train/total_risk``.
* Fig. 9: success rate of the periodic evaluations during training
  (``eval/<env>/SR``), one panel per env, mean ± std over seeds.
* Figs. 10 and 11: bars of SR and CR (10) and MNR and MNS (11) per scenario and
  method: the table's cells (mean over seeds and tasks with the 95 % interval of
  :mod:`.statistics`), recomputed from the per-episode records.
The trajectory figures (8 and 12) are in :mod:`.trajectory_figures`. Which MLflow
experiment holds the runs comes from ``./experiments.toml`` (fig7 → table3, fig8/fig9 →
table4, fig11 → fig10, fig12 → table5), as for ``prsa table``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.errors import NotFoundError
from prsa_cli.evaluation.metrics import METRICS
from prsa_cli.evaluation.trajectory_figure import pyplot, save_figure
from prsa_cli.reporting.eval_sets import row_position
from prsa_cli.reporting.tables import Layout, resolve_layout, table_from_store
from prsa_cli.tracking.records import TrainRun
from prsa_cli.tracking.runs import latest_train_runs, metric_history

if TYPE_CHECKING:
    from prsa_cli.tracking.store import Store


def open_layout(which: str) -> tuple[Store, Layout]:
    """The store, and the layout of figure ``which`` (its experiment and report settings)."""
    from prsa_cli.tracking.store import Store

    return Store.open(create=False), resolve_layout(which)


def _by_config(runs: Sequence[TrainRun], positions: Mapping[str, int]) -> list[tuple[str, list[TrainRun]]]:
    """Training runs grouped by configuration label, in the spec's order."""
    groups: dict[tuple[int, str], list[TrainRun]] = {}
    for run in runs:
        groups.setdefault((row_position(run, positions), run.label), []).append(run)
    return [(label, sorted(rs, key=lambda r: r.seed)) for (_, label), rs in sorted(groups.items())]


def _history(store: Store, run: TrainRun, key: str) -> tuple[np.ndarray, np.ndarray]:
    dedup: dict[int, float] = {}
    for step, _, value in metric_history(store, run.run_id, key):  # in (step, timestamp) order
        dedup[step] = value  # a resumed run may log a step twice: the later value wins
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


def _need(runs: Sequence[TrainRun], layout: Layout) -> None:
    if not runs:
        raise NotFoundError(
            f"no finished training runs in MLflow experiment '{layout.tracking}' for {layout.name}. "
            f"Fix: prsa train experiments.toml --exp {layout.name}"
        )


def _trained_by(store: Store, runs: Sequence[TrainRun]) -> str:
    """The provenance line of a figure drawn from training curves alone."""
    from prsa_cli.reporting.provenance import provenance_of

    return provenance_of(store, (r.run_id for r in runs), ()).text()


# =========================================================================== Fig. 7
def draw_figure7(out: Path, which: str = "7") -> Path:
    """Average extrinsic reward and total navigation risk during training (windows of 12 episodes)."""
    store, layout = open_layout(which)
    runs = latest_train_runs(store, layout.tracking)
    _need(runs, layout)
    window = layout.report.window if layout.report else 12
    plt = pyplot()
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
    return save_figure(fig, out, rows, note=_trained_by(store, runs))


# =========================================================================== Fig. 9
RETURN_WINDOW = 20  # [episodes] moving average of the training return in Fig. 9's last panel


def _moving_return(store: Store, run: TrainRun) -> tuple[np.ndarray, np.ndarray]:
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
    store, layout = open_layout(which)
    runs = latest_train_runs(store, layout.tracking)
    _need(runs, layout)
    envs: list[str] = []
    for run in runs:
        for key in run.metrics:
            if key.startswith("eval/") and key.endswith("/SR"):
                env = key[len("eval/") : -len("/SR")]
                if env not in envs:
                    envs.append(env)
    if not envs:
        raise NotFoundError(f"the runs of '{layout.tracking}' logged no periodic evaluation (eval/<env>/SR).")
    order = ["train", "senv0", "senv1", "senv2", "senv3"]
    envs.sort(key=lambda e: (order.index(e) if e in order else len(order), e))
    plt = pyplot()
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
    return save_figure(fig, out, rows, note=_trained_by(store, runs))


# =========================================================================== Figs. 10 and 11
def _bars(out: Path, which: str, default_metrics: Sequence[str]) -> Path:
    store, layout = open_layout(which)
    metrics = list(layout.report.metrics) if layout.report else list(default_metrics)
    table = table_from_store(store, layout, metrics=metrics)
    rows: list[dict[str, Any]] = []
    envs = list(dict.fromkeys(r.env for r in table.rows))
    configs = list(dict.fromkeys(r.configuration for r in table.rows))
    plt = pyplot()
    fig, axes = plt.subplots(1, len(metrics), figsize=(5.5 * len(metrics), 3.8), squeeze=False)
    width = 0.8 / max(len(configs), 1)
    for ax, metric in zip(axes[0], metrics, strict=True):
        for j, label in enumerate(configs):
            means, below, above = [], [], []
            for env in envs:
                row = next((r for r in table.rows if r.configuration == label and r.env == env), None)
                cell = row.cells[metric] if row else None
                known = cell is not None and math.isfinite(cell.mean) and math.isfinite(cell.ci_low)
                means.append(cell.mean if cell and math.isfinite(cell.mean) else np.nan)
                below.append(cell.mean - cell.ci_low if cell and known else 0.0)
                above.append(cell.ci_high - cell.mean if cell and known else 0.0)
                if cell is not None:
                    rows.append(
                        {
                            "configuration": label,
                            "env": env,
                            "metric": metric,
                            "mean": cell.mean,
                            "ci_low": cell.ci_low,
                            "ci_high": cell.ci_high,
                            "seeds_x_tasks": cell.estimate.size(),
                            "iqm": cell.iqm,
                            "n_seeds": cell.n,
                            "per_seed": json.dumps(list(cell.per_seed)),
                        }
                    )
            xs = np.arange(len(envs)) + (j - (len(configs) - 1) / 2) * width
            ax.bar(xs, means, width, yerr=[below, above], capsize=2, label=label)
        unit = METRICS[metric].unit
        ax.set_ylabel(f"{metric} ({unit})" if unit else metric)
        ax.set_xticks(np.arange(len(envs)), envs)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(
        f"{layout.title}\n(mean over seeds and tasks, bars: 95 % hierarchical-bootstrap interval; "
        "from the per-episode records)",
        fontsize=9,
    )
    return save_figure(fig, out, rows, note=table.provenance.text() if table.provenance else None)


def draw_figure10(out: Path, which: str = "10") -> Path:
    """SR and CR per scenario (S, D1, D2) and method."""
    return _bars(out, which, ("SR", "CR"))


def draw_figure11(out: Path, which: str = "11") -> Path:
    """MNR and MNS per scenario (S, D1, D2) and method."""
    return _bars(out, which, ("MNR", "MNS"))
