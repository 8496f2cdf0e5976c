"""Tables of the paper, built only from tracked runs.

``prsa table N`` reads the per-episode records that ``prsa eval`` logged (artifact
``records/<env>.json`` of each evaluation run), recomputes every metric with
:mod:`prsa_cli.env.metrics`, and aggregates over seeds (:mod:`.stats`): mean ± std
of the per-seed values, and the IQM with a stratified-bootstrap CI. The layout (which
metrics, one row per env or envs pooled) comes from the experiment's ``report``
table; no number is ever typed in.

Rates (SR, CR, LR) are shown in percent.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.errors import NotFoundError
from prsa_cli.experiments.spec import ReportSpec
from prsa_cli.experiments.stats import Summary, summarize
from prsa_cli.fileio import atomic_write
from prsa_cli.tracking import runs as tags

if TYPE_CHECKING:
    from mlflow.entities import Run
    from rich.table import Table as RichTable

    from prsa_cli.tracking.store import Store


@dataclass(frozen=True)
class MetricDef:
    fn: Callable[[Sequence[EpisodeRecord]], float]
    rate: bool  # shown in percent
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

# ``prsa table N``: the paper's numbering → the experiment declared in experiments.toml
TABLE_EXPERIMENTS = {
    "3": "table3",
    "4": "table4",
    "5": "table5",
    "7": "fig7",
    "8": "fig8",
    "9": "fig9",
    "10": "fig10",
    "11": "fig11",
    "12": "fig12",
}


def metric_value(name: str, records: Sequence[EpisodeRecord]) -> float:
    """Metric ``name`` of ``records`` in display units (rates in %)."""
    definition = METRICS[name]
    return definition.display(definition.fn(records))


@dataclass(frozen=True)
class EvalSet:
    """The records of one (configuration, seed, env) evaluation, with where they came from."""

    configuration: str
    label: str
    order: int
    seed: int
    env: str
    records: tuple[EpisodeRecord, ...]
    train_run: str
    eval_run: str


@dataclass
class TableRow:
    configuration: str
    env: str  # "all" when the envs are pooled
    cells: dict[str, Summary]
    seeds: tuple[int, ...]


@dataclass
class Table:
    title: str
    experiment: str
    metrics: list[str]
    per_env: bool
    ci: float
    rows: list[TableRow]
    envs: list[str]
    sources: list[EvalSet] = field(default_factory=list)

    # --------------------------------------------------------------- rendering
    def header(self) -> list[str]:
        cols = ["configuration"] + (["env"] if self.per_env else [])
        for name in self.metrics:
            unit = METRICS[name].unit
            cols.append(f"{name} ({unit})" if unit else name)
        return cols

    def _cell(self, s: Summary, digits: int) -> str:
        if not math.isfinite(s.mean):
            return "n/a"
        return f"{s.mean:.{digits}f} ± {s.std:.{digits}f}"

    def _iqm(self, s: Summary, digits: int) -> str:
        if not math.isfinite(s.iqm):
            return "n/a"
        return f"{s.iqm:.{digits}f} [{s.ci_low:.{digits}f}, {s.ci_high:.{digits}f}]"

    @staticmethod
    def _digits(metric: str) -> int:
        return 1 if METRICS[metric].rate else 3

    def to_markdown(self) -> str:
        head = self.header()
        lines = [f"**{self.title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in self.rows:
            cells = [row.configuration] + ([row.env] if self.per_env else [])
            for name in self.metrics:
                s = row.cells[name]
                cells.append(f"{self._cell(s, self._digits(name))}<br>IQM {self._iqm(s, self._digits(name))}")
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", self.footnote()]
        return "\n".join(lines) + "\n"

    def footnote(self) -> str:
        n = sorted({len(r.seeds) for r in self.rows})
        return (
            f"mean ± std (ddof = 1) over {'/'.join(map(str, n))} seed(s); IQM with a stratified bootstrap "
            f"{self.ci * 100:.0f}% CI. Envs: {', '.join(self.envs)}"
            + ("" if self.per_env else " (pooled: per-seed value = mean over envs)")
            + f". Computed from the per-episode records of {len({s.eval_run for s in self.sources})} "
            f"evaluation run(s) in MLflow experiment '{self.experiment}'."
        )

    def to_csv(self) -> str:
        buf = io.StringIO()
        writer = csv.writer(buf)
        writer.writerow(
            [
                "configuration",
                "env",
                "metric",
                "mean",
                "std",
                "iqm",
                "ci_low",
                "ci_high",
                "n_seeds",
                "per_seed",
            ]
        )
        for row in self.rows:
            for name in self.metrics:
                s = row.cells[name]
                writer.writerow(
                    [
                        row.configuration,
                        row.env,
                        name,
                        s.mean,
                        s.std,
                        s.iqm,
                        s.ci_low,
                        s.ci_high,
                        s.n,
                        json.dumps(dict(zip(row.seeds, s.per_seed, strict=True))),
                    ]
                )
        return buf.getvalue()

    def to_latex(self) -> str:
        head = [_tex(h) for h in self.header()]
        spec = "l" * (2 if self.per_env else 1) + "c" * len(self.metrics)
        lines = [
            "\\begin{table}[t]",
            "\\centering",
            f"\\caption{{{_tex(self.title)}}}",
            f"\\begin{{tabular}}{{{spec}}}",
            "\\toprule",
            " & ".join(head) + " \\\\",
            "\\midrule",
        ]
        for row in self.rows:
            cells = [_tex(row.configuration)] + ([_tex(row.env)] if self.per_env else [])
            for name in self.metrics:
                s = row.cells[name]
                d = self._digits(name)
                cells.append("n/a" if not math.isfinite(s.mean) else f"${s.mean:.{d}f} \\pm {s.std:.{d}f}$")
            lines.append(" & ".join(cells) + " \\\\")
        lines += ["\\bottomrule", "\\end{tabular}", f"\\\\[2pt]{{\\footnotesize {_tex(self.footnote())}}}"]
        lines += ["\\end{table}"]
        return "\n".join(lines) + "\n"

    def to_rich(self) -> RichTable:
        from rich.table import Table as RichTable

        table = RichTable(title=self.title, caption=self.footnote(), caption_justify="left")
        for col in self.header():
            table.add_column(col, justify="left" if col in ("configuration", "env") else "right")
        for row in self.rows:
            cells = [row.configuration] + ([row.env] if self.per_env else [])
            for name in self.metrics:
                s = row.cells[name]
                d = self._digits(name)
                cells.append(f"{self._cell(s, d)}\n[dim]IQM {self._iqm(s, d)}[/dim]")
            table.add_row(*cells)
        return table

    def as_json(self) -> dict[str, Any]:
        return {
            "title": self.title,
            "experiment": self.experiment,
            "metrics": self.metrics,
            "per_env": self.per_env,
            "envs": self.envs,
            "rows": [
                {
                    "configuration": r.configuration,
                    "env": r.env,
                    "seeds": list(r.seeds),
                    "cells": {
                        k: {
                            "mean": v.mean,
                            "std": v.std,
                            "iqm": v.iqm,
                            "ci": [v.ci_low, v.ci_high],
                            "per_seed": list(v.per_seed),
                        }
                        for k, v in r.cells.items()
                    },
                }
                for r in self.rows
            ],
        }

    def write(self, out_dir: Path, stem: str) -> list[Path]:
        out_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for suffix, text in ((".md", self.to_markdown()), (".csv", self.to_csv()), (".tex", self.to_latex())):
            path = out_dir / f"{stem}{suffix}"
            atomic_write(path, text)
            written.append(path)
        return written


def _tex(text: str) -> str:
    for a, b in (
        ("\\", "\\textbackslash{}"),
        ("&", "\\&"),
        ("%", "\\%"),
        ("_", "\\_"),
        ("#", "\\#"),
        ("±", "$\\pm$"),
    ):
        text = text.replace(a, b)
    return text


# =========================================================================== building
def build_table(sets: Sequence[EvalSet], report: ReportSpec, *, title: str, experiment: str) -> Table:
    """Aggregate ``sets`` into rows: per configuration (and env when ``report.per_env``)."""
    if not sets:
        raise NotFoundError(f"no evaluation records for experiment '{experiment}'")
    envs = list(dict.fromkeys(s.env for s in sets))  # first appearance: the spec's evaluation order
    configs = sorted({(s.order, s.label) for s in sets})
    rows: list[TableRow] = []
    for _, label in configs:
        mine = [s for s in sets if s.label == label]
        seeds = tuple(sorted({s.seed for s in mine}))
        groups = [[e] for e in envs] if report.per_env else [envs]
        for group in groups:
            cells: dict[str, Summary] = {}
            for name in report.metrics:
                scores = np.full((len(seeds), len(group)), np.nan)
                for i, seed in enumerate(seeds):
                    for j, env in enumerate(group):
                        recs = [r for s in mine if s.seed == seed and s.env == env for r in s.records]
                        if recs:
                            scores[i, j] = metric_value(name, recs)
                cells[name] = summarize(
                    scores, resamples=report.bootstrap, ci=report.ci, seed=report.bootstrap_seed
                )
            present = tuple(
                seed for i, seed in enumerate(seeds) if any(s.seed == seed and s.env in group for s in mine)
            )
            if present:
                rows.append(TableRow(label, group[0] if report.per_env else "all", cells, present))
    return Table(title, experiment, list(report.metrics), report.per_env, report.ci, rows, envs, list(sets))


# =========================================================================== MLflow
def latest_train_runs(store: Store, experiment: str) -> list[Run]:
    """The newest FINISHED training run of each (configuration, seed) in ``experiment``."""
    found = store.experiment(experiment)
    if found is None:
        raise NotFoundError(
            f"no MLflow experiment '{experiment}' in {store.uri}. Fix: train it first "
            f"(prsa train experiments.toml --exp {experiment}), or check MLFLOW_TRACKING_URI."
        )
    runs = tags.all_runs(store, run_type="train", experiments=[experiment])
    best: dict[tuple[str, str], Run] = {}
    for run in runs:  # newest first
        if run.info.status != "FINISHED":
            continue
        key = (run.data.tags.get(tags.CONFIGURATION, ""), run.data.tags.get(tags.SEED, ""))
        best.setdefault(key, run)
    return list(best.values())


def row_position(run: Run, positions: Mapping[str, int] | None = None) -> int:
    """Where a training run's configuration goes in a table: its place in the spec when the spec
    is known (``positions``), else the ``prsa.config_index`` it was trained with."""
    t = run.data.tags
    logged = int(t.get(tags.CONFIG_INDEX, "0") or 0)
    if not positions:
        return logged
    return positions.get(t.get(tags.CONFIGURATION, ""), len(positions) + logged)


def collect_eval_sets(
    store: Store, experiment: str, positions: Mapping[str, int] | None = None
) -> tuple[list[EvalSet], list[Run]]:
    """Every (configuration, seed, env) record set of the latest evaluations in ``experiment``.

    For each training run the newest FINISHED evaluation run that covers an env wins; only
    evaluations of the deployment its configuration declares count (an evaluation with
    ``prsa eval --shield on`` of a plain configuration stays out of its table).
    Returns the sets and the training runs that had no evaluation at all, ordered by
    :func:`row_position`.
    """
    trains = latest_train_runs(store, experiment)
    evals = tags.all_runs(store, run_type="eval", experiments=[experiment])
    sets: list[EvalSet] = []
    missing: list[Run] = []
    for run in trains:
        rid = run.info.run_id
        mine = tags.deployed_evaluations(run, evals)
        covered: set[str] = set()
        for ev in mine:  # newest first
            for env in json.loads(ev.data.tags.get(tags.ENVS, "[]")):
                if env in covered:
                    continue
                path = store.fetch_artifact(ev, f"records/{_safe(env)}.json")
                if path is None:
                    continue
                covered.add(env)
                sets.append(
                    EvalSet(
                        configuration=run.data.tags.get(tags.CONFIGURATION, ""),
                        label=run.data.tags.get(tags.LABEL, run.data.tags.get(tags.CONFIGURATION, "")),
                        order=row_position(run, positions),
                        seed=int(run.data.tags.get(tags.SEED, "0") or 0),
                        env=env,
                        records=tuple(m.read_records_json(path)),
                        train_run=rid,
                        eval_run=ev.info.run_id,
                    )
                )
        if not covered:
            missing.append(run)
    order = {e: i for i, e in enumerate(_spec_env_order(trains))}
    sets.sort(key=lambda s: (s.order, s.label, s.seed, order.get(s.env, len(order))))
    return sets, missing


def _spec_env_order(trains: Sequence[Run]) -> list[str]:
    for run in trains:
        envs = run.data.tags.get(tags.EVAL_ENVS)
        if envs:
            return list(json.loads(envs))
    return []


def report_of(trains: Sequence[Run]) -> ReportSpec:
    """The report layout logged with the newest training run (tag ``prsa.report``)."""
    for run in sorted(trains, key=lambda r: -r.info.start_time):
        text = run.data.tags.get(tags.REPORT)
        if text:
            return ReportSpec.model_validate_json(text)
    return ReportSpec()


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_.@" else "_" for ch in name)


@dataclass(frozen=True)
class Layout:
    """What a table or figure shows: the experiment, where its runs are, and the report settings."""

    name: str
    tracking: str
    title: str
    report: ReportSpec | None
    positions: Mapping[str, int] = field(default_factory=dict)  # configuration -> its row, in spec order


def resolve_layout(which: str, spec_file: Path | None = None) -> Layout:
    """``"3"`` → experiment ``table3``; its layout from ``spec_file`` (default ``./experiments.toml``).

    Only the layout is read from the spec (metrics, per-env rows, the MLflow experiment
    holding the runs); without a spec that declares the experiment, the runs' own
    ``prsa.report`` tag is used.
    """
    from prsa_cli.experiments.spec import experiment_names, load_experiment

    name = TABLE_EXPERIMENTS.get(which, which)
    candidate = spec_file or Path("experiments.toml")
    if spec_file is not None or (candidate.is_file() and name in experiment_names(candidate)):
        spec = load_experiment(candidate, name, check_files=False)
        title = f"{name}: {spec.description}" if spec.description else name
        positions = {c.name: spec.position(c.name) for c in spec.configurations}
        return Layout(name, spec.tracking_name, title, spec.report, positions)
    return Layout(name, name, name, None)


def make_table(which: str, *, spec_file: Path | None, out_dir: Path | None) -> tuple[Table, list[Path]]:
    """``prsa table WHICH``: paper table ``WHICH`` (or experiment ``WHICH``'s table), written to files.

    Every number comes from the MLflow runs (the logged per-episode records).
    """
    from prsa_cli.tracking.store import Store, runs_dir

    layout = resolve_layout(which, spec_file)
    store = Store.open(create=False)
    table = table_from_store(store, layout)
    written = table.write(out_dir or runs_dir() / "reports", layout.name)
    return table, written


def table_from_store(store: Store, layout: Layout, metrics: Sequence[str] | None = None) -> Table:
    sets, missing = collect_eval_sets(store, layout.tracking, layout.positions)
    if not sets:
        hint = f" ({len(missing)} finished training run(s) have no evaluation yet)" if missing else ""
        raise NotFoundError(
            f"no evaluated runs in MLflow experiment '{layout.tracking}'{hint}. "
            f"Fix: prsa eval --exp {layout.tracking}"
        )
    report = layout.report or report_of(latest_train_runs(store, layout.tracking))
    if metrics is not None:
        report = report.model_copy(update={"metrics": list(metrics)})
    return build_table(sets, report, title=layout.title, experiment=layout.tracking)
