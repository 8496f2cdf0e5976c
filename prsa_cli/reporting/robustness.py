"""The robustness table and figure (issue 34): how much each method loses on a real sensor.

The ``robustness`` experiment evaluates every method on the same worlds at the sensor levels
``none``, ``realistic`` and ``harsh`` (env labels ``WORLD:LEVEL``, e.g. ``senv1:realistic``;
a label without a level is at ``none``). Each world's task list is the same at every level, so
a level's change from ``none`` is a per-task difference, ``metric(level) − metric(none)``, of
the same seed and task: its interval is the hierarchical bootstrap of :mod:`.statistics` over
those differences (paired by seed and task). The claim's ``drop/SR`` is the SR lost,
``SR(none) − SR(level)`` (:func:`drop_sample`).
"""

from __future__ import annotations

import csv
import io
import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.errors import NotFoundError
from prsa_cli.evaluation.metrics import METRICS
from prsa_cli.fileio import atomic_write
from prsa_cli.reporting.eval_sets import EvalSet, collect_eval_sets
from prsa_cli.reporting.provenance import Provenance, of_sets
from prsa_cli.reporting.samples import sample_of
from prsa_cli.reporting.statistics import Estimate, Sample, Summary, estimate_mean, make_sample, summarize

if TYPE_CHECKING:
    from rich.table import Table as RichTable

    from prsa_cli.tracking.store import Store

EXPERIMENT = "robustness"
LEVELS = ("none", "realistic", "harsh")
METRIC_NAMES = ("SR", "CR", "MNR")
DROP = "drop/"  # a claim's metric "drop/SR": SR(none) − SR(level), per task
POOLED = "all"  # the row of every world together (mean over worlds)


def split_label(env: str) -> tuple[str, str]:
    """``"senv1:realistic"`` → ``("senv1", "realistic")``; a label without a level is at none."""
    world, _, level = env.partition(":")
    return world, level or "none"


def _none_label(env: str, present: set[str]) -> str:
    """The label of ``env``'s world at level none among ``present`` (``W:none`` or plain ``W``)."""
    world, _ = split_label(env)
    return f"{world}:none" if f"{world}:none" in present else world


def change_sample(
    sets: Sequence[EvalSet], envs: Sequence[str], metric: str, select: Callable[[EvalSet], bool]
) -> Sample:
    """Per-task ``metric(env) − metric(env's world at none)`` over ``envs``, for the seeds that ran
    both; empty (no seeds) where a side is missing or the two task lists differ in size."""
    present = {s.env for s in sets}
    base = [_none_label(e, present) for e in envs]
    sample, seeds = sample_of(sets, [*envs, *base], metric, select)
    if not seeds:
        return Sample((), ())
    n = len(envs)
    level, none = sample.values[:n], sample.values[n:]
    if any(a.shape != b.shape for a, b in zip(level, none, strict=True)):
        return Sample((), ())  # not the same fixed task lists: no pairing
    return make_sample([a - b for a, b in zip(level, none, strict=True)], seeds, sample.deterministic)


def drop_sample(
    sets: Sequence[EvalSet], envs: Sequence[str], metric: str, select: Callable[[EvalSet], bool]
) -> Sample:
    """Per-task loss ``metric(none) − metric(env)`` (``metric`` without the ``drop/`` prefix)."""
    change = change_sample(sets, envs, metric.removeprefix(DROP), select)
    return (
        make_sample([-v for v in change.values], change.seeds, change.deterministic)
        if change.seeds
        else change
    )


@dataclass
class RobustnessRow:
    configuration: str
    world: str  # POOLED for every world together
    level: str
    seeds: tuple[int, ...]
    cells: dict[str, Summary]
    changes: dict[str, Estimate]  # metric(level) − metric(none); absent at level none


@dataclass
class RobustnessTable:
    title: str
    experiment: str
    metrics: list[str]
    rows: list[RobustnessRow]
    worlds: list[str]
    eval_runs: int
    provenance: Provenance | None = None  # the commits of the runs behind it (set from the store)

    def header(self) -> list[str]:
        cols = ["configuration", "world", "level", "seeds × tasks"]
        for name in self.metrics:
            unit = METRICS[name].unit
            cols += [f"{name} ({unit})" if unit else name, f"{name} − none"]
        return cols

    @staticmethod
    def _digits(metric: str) -> int:
        return 1 if METRICS[metric].rate else 3

    def cells_of(self, row: RobustnessRow) -> list[str]:
        sizes = ", ".join(sorted({c.estimate.size() for c in row.cells.values() if c.estimate.seeds}))
        out = [row.configuration, row.world, row.level, sizes]
        for name in self.metrics:
            digits = self._digits(name)
            change = row.changes.get(name)
            out += [row.cells[name].estimate.text(digits), change.text(digits) if change else ""]
        return out

    def footnote(self) -> str:
        return (
            "mean over seeds and tasks [95 % percentile interval of a hierarchical bootstrap: seeds, "
            "then the fixed tasks]; '− none': the level's per-task change from the same world's tasks "
            "at level none (same seed and task: a paired interval; a negative SR change is SR lost). "
            f"World '{POOLED}': mean over {', '.join(self.worlds)}. *: no resample varies; 'det.': "
            "the seeds' records are identical. Computed from the per-episode records of "
            f"{self.eval_runs} evaluation run(s) in MLflow experiment '{self.experiment}'."
        )

    def to_markdown(self) -> str:
        head = self.header()
        lines = [f"**{self.title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(self.cells_of(r)) + " |" for r in self.rows]
        tail = [] if self.provenance is None else ["", self.provenance.text()]
        return "\n".join([*lines, "", self.footnote(), *tail]) + "\n"

    def to_csv(self) -> str:
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(["configuration", "world", "level", "metric", "mean", "ci_low", "ci_high",
                         "n_seeds", "n_tasks", "change", "change_low", "change_high"])  # fmt: skip
        for r in self.rows:
            for name in self.metrics:
                e, c = r.cells[name].estimate, r.changes.get(name)
                change = (c.value, c.low, c.high) if c else ("", "", "")
                size = (e.seeds[0] if e.seeds else 0, e.tasks[0] if e.tasks else 0)
                writer.writerow(
                    [r.configuration, r.world, r.level, name, e.value, e.low, e.high, *size, *change]
                )
        return buf.getvalue()

    def to_rich(self) -> RichTable:
        from rich.table import Table as RichTable

        caption = self.footnote() + ("" if self.provenance is None else f" {self.provenance.text()}")
        table = RichTable(title=self.title, caption=caption, caption_justify="left")
        for col in self.header():
            table.add_column(col, justify="left" if col in ("configuration", "world", "level") else "right")
        for r in self.rows:
            table.add_row(*self.cells_of(r))
        return table

    def as_json(self) -> dict[str, Any]:
        def est(e: Estimate) -> dict[str, Any]:
            return {"mean": e.value, "ci": [e.low, e.high], "seeds_x_tasks": e.size()}

        rows = [
            {"configuration": r.configuration, "world": r.world, "level": r.level, "seeds": list(r.seeds),
             "cells": {k: est(v.estimate) for k, v in r.cells.items()},
             "changes": {k: est(v) for k, v in r.changes.items()}}
            for r in self.rows
        ]  # fmt: skip
        provenance = None if self.provenance is None else self.provenance.as_json()
        return {"title": self.title, "experiment": self.experiment, "metrics": self.metrics, "rows": rows,
                "provenance": provenance}  # fmt: skip

    def write(self, out_dir: Path, stem: str = EXPERIMENT) -> list[Path]:
        out_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for suffix, text in ((".md", self.to_markdown()), (".csv", self.to_csv())):
            atomic_write(out_dir / f"{stem}{suffix}", text)
            written.append(out_dir / f"{stem}{suffix}")
        return written


def _row(
    sets: Sequence[EvalSet], label: str, world: str, level: str, envs: Sequence[str], metrics: Sequence[str]
) -> RobustnessRow | None:
    """One (method, world, level) row over ``envs`` (one world's label, or every world's)."""

    def mine(s: EvalSet) -> bool:
        return s.label == label

    cells: dict[str, Summary] = {}
    changes: dict[str, Estimate] = {}
    seeds: tuple[int, ...] = ()
    for name in metrics:
        sample, seeds = sample_of(sets, envs, name, mine)
        if not seeds:
            return None
        cells[name] = summarize(sample)
        if level != "none":
            change = change_sample(sets, envs, name, mine)
            if change.seeds:
                changes[name] = estimate_mean(change)
    return RobustnessRow(label, world, level, seeds, cells, changes)


def build_robustness(
    sets: Sequence[EvalSet], *, title: str = EXPERIMENT, experiment: str = EXPERIMENT,
    metrics: Sequence[str] = METRIC_NAMES,
) -> RobustnessTable:  # fmt: skip
    """Rows per method (spec order) × level × world (and every world pooled)."""
    if not sets:
        raise NotFoundError(f"no evaluation records for experiment '{experiment}'")
    envs = list(dict.fromkeys(s.env for s in sets))
    worlds = list(dict.fromkeys(split_label(e)[0] for e in envs))
    levels = [lv for lv in LEVELS if any(split_label(e)[1] == lv for e in envs)]
    levels += sorted({split_label(e)[1] for e in envs} - set(levels))  # a custom level: after
    rows: list[RobustnessRow] = []
    for _, label in sorted({(s.order, s.label) for s in sets}):
        for level in levels:
            at_level = [e for e in envs if split_label(e)[1] == level]
            groups = [(w, [e for e in at_level if split_label(e)[0] == w]) for w in worlds]
            groups.append((POOLED, at_level))
            for world, group in groups:
                row = _row(sets, label, world, level, group, metrics) if group else None
                if row is not None:
                    rows.append(row)
    runs = len({s.eval_run for s in sets})
    return RobustnessTable(title, experiment, list(metrics), rows, worlds, runs)


def robustness_from_store(store: Store, spec_file: Path | None = None) -> RobustnessTable:
    """The robustness table of the runs in ``store`` (layout and title from the spec file)."""
    from prsa_cli.reporting.tables import resolve_layout

    layout = resolve_layout(EXPERIMENT, spec_file)
    sets, _ = collect_eval_sets(store, layout.tracking, layout.positions)
    if not sets:
        raise NotFoundError(
            f"no evaluated runs in MLflow experiment '{layout.tracking}'. Fix: prsa sweep "
            f"experiments.toml --exp {EXPERIMENT} --eval (and --exp {EXPERIMENT}-planners)"
        )
    metrics = list(layout.report.metrics) if layout.report else list(METRIC_NAMES)
    table = build_robustness(sets, title=layout.title, experiment=layout.tracking, metrics=metrics)
    table.provenance = of_sets(store, sets)
    return table


def make_robustness_table(
    *, spec_file: Path | None, out_dir: Path | None
) -> tuple[RobustnessTable, list[Path]]:
    """``prsa table robustness``: the table, written as .md and .csv."""
    from prsa_cli.tracking.store import Store, runs_dir

    table = robustness_from_store(Store.open(create=False), spec_file)
    return table, table.write(out_dir or runs_dir() / "reports")


MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def draw_robustness(out: Path, which: str = EXPERIMENT) -> Path:
    """``prsa figure robustness``: SR against sensor level, one line per method, one panel per
    world and one for every world pooled; bars: the 95 % interval. The CSV holds each point."""
    from prsa_cli.evaluation.trajectory_figure import pyplot, save_figure
    from prsa_cli.tracking.store import Store

    if which != EXPERIMENT:
        raise NotFoundError(f"the robustness figure is drawn from experiment '{EXPERIMENT}', not '{which}'")
    table = robustness_from_store(Store.open(create=False))
    panels = [*table.worlds, POOLED]
    levels = list(dict.fromkeys(r.level for r in table.rows))
    methods = list(dict.fromkeys(r.configuration for r in table.rows))
    plt = pyplot()
    cols = min(4, len(panels))
    grid = (math.ceil(len(panels) / cols), cols)
    fig, axes = plt.subplots(*grid, figsize=(3.6 * grid[1], 3.0 * grid[0]), squeeze=False)
    points: list[dict[str, Any]] = []
    for ax, world in zip(axes.ravel(), panels, strict=False):
        for method in methods:
            cells = {r.level: r.cells["SR"].estimate for r in table.rows
                     if r.configuration == method and r.world == world and "SR" in r.cells}  # fmt: skip
            xs = [i for i, lv in enumerate(levels) if lv in cells]
            ys = np.array([cells[levels[i]].value for i in xs])
            low = np.array([cells[levels[i]].low for i in xs])
            high = np.array([cells[levels[i]].high for i in xs])
            known = np.isfinite(low) & np.isfinite(high)
            err = [np.where(known, ys - low, 0.0), np.where(known, high - ys, 0.0)]
            k = methods.index(method)  # tab20 and a marker cycle: a dozen methods stay apart
            style = {"color": plt.get_cmap("tab20")(k % 20), "marker": MARKERS[k % len(MARKERS)]}
            ax.errorbar(xs, ys, yerr=err, capsize=2, label=method, **style)
            for i in xs:
                e = cells[levels[i]]
                points.append({"configuration": method, "world": world, "level": levels[i], "SR": e.value,
                               "ci_low": e.low, "ci_high": e.high, "seeds_x_tasks": e.size()})  # fmt: skip
        ax.set_title(world, fontsize=9)
        ax.set_xticks(range(len(levels)), levels)
        ax.set_ylabel("SR (%)")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    axes[0][0].legend(fontsize=6)
    fig.suptitle(
        textwrap.fill(table.title, 150)
        + "\n(SR against sensor level; bars: 95 % hierarchical-bootstrap interval)",
        fontsize=9,
    )
    return save_figure(fig, out, points, note=table.provenance.text() if table.provenance else None)
