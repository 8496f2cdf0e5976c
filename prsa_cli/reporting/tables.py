"""Tables of the paper, built only from tracked runs.

``prsa table N`` reads the per-episode records that ``prsa eval`` logged (artifact
``records/<env>.json`` of each evaluation run, :mod:`.eval_sets`), recomputes every metric
(:mod:`prsa_cli.evaluation.metrics`) per task, and aggregates with :mod:`.statistics`: the mean
over seeds and tasks with its 95 % hierarchical-bootstrap interval, the number of seeds × tasks
behind it, and the IQM of the seeds only where there are at least 5. The layout (which
metrics, one row per env or envs pooled) comes from the experiment's ``report``
table; no number is ever typed in.

Rates (SR, CR, LR) are shown in percent.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from prsa_cli.errors import NotFoundError
from prsa_cli.evaluation.metrics import METRICS
from prsa_cli.experiments.spec import ReportSpec
from prsa_cli.fileio import atomic_write
from prsa_cli.reporting.eval_sets import EvalSet, collect_eval_sets, report_of
from prsa_cli.reporting.provenance import Provenance, of_sets
from prsa_cli.reporting.samples import sample_of
from prsa_cli.reporting.statistics import IQM_MIN_SEEDS, Summary, summarize
from prsa_cli.tracking.runs import latest_train_runs

if TYPE_CHECKING:
    from rich.table import Table as RichTable

    from prsa_cli.tracking.store import Store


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
    provenance: Provenance | None = None  # the commits of the runs behind it (set from the store)

    # --------------------------------------------------------------- rendering
    def header(self) -> list[str]:
        cols = ["configuration"] + (["env"] if self.per_env else []) + ["seeds × tasks"]
        for name in self.metrics:
            unit = METRICS[name].unit
            cols.append(f"{name} ({unit})" if unit else name)
        return cols

    @staticmethod
    def _cell(s: Summary, digits: int) -> str:
        """``mean [low, high]``, and ``IQM x`` from IQM_MIN_SEEDS seeds on."""
        robust = f"; IQM {s.iqm:.{digits}f}" if math.isfinite(s.iqm) else ""
        return s.estimate.text(digits) + robust

    @staticmethod
    def _size(row: TableRow) -> str:
        sizes = {c.estimate.size() for c in row.cells.values() if c.estimate.seeds}
        return ", ".join(sorted(sizes))

    @staticmethod
    def _digits(metric: str) -> int:
        return 1 if METRICS[metric].rate else 3

    def to_markdown(self) -> str:
        head = self.header()
        lines = [f"**{self.title}**", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in self.rows:
            cells = [row.configuration] + ([row.env] if self.per_env else []) + [self._size(row)]
            for name in self.metrics:
                cells.append(self._cell(row.cells[name], self._digits(name)))
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", self.footnote()]
        if self.provenance is not None:
            lines += ["", self.provenance.text()]
        return "\n".join(lines) + "\n"

    def caption(self) -> str:
        """The footnote, then the provenance line."""
        return self.footnote() + ("" if self.provenance is None else f" {self.provenance.text()}")

    def footnote(self) -> str:
        n = sorted({len(r.seeds) for r in self.rows})
        return (
            f"mean over seeds and tasks [{self.ci * 100:.0f} % percentile interval of a hierarchical "
            "bootstrap: seeds, then the fixed tasks, resampled; a task evaluated several times counts "
            "once]; *: no resample varies (every seed and task alike); 'det.': every seed's records "
            "are identical (a deterministic method), so only its tasks are resampled. "
            f"{'/'.join(map(str, n))} seed(s) per row: the IQM is shown only from {IQM_MIN_SEEDS} seeds on. "
            f"Envs: {', '.join(self.envs)}"
            + ("" if self.per_env else " (pooled: mean over envs)")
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
                "ci_low",
                "ci_high",
                "level",
                "n_seeds",
                "n_tasks",
                "deterministic",
                "iqm",
                "per_seed",
            ]
        )
        for row in self.rows:
            for name in self.metrics:
                s = row.cells[name]
                e = s.estimate
                writer.writerow(
                    [
                        row.configuration,
                        row.env,
                        name,
                        s.mean,
                        s.ci_low,
                        s.ci_high,
                        e.level,
                        e.seeds[0] if e.seeds else 0,
                        e.tasks[0] if e.tasks else 0,
                        bool(e.deterministic and e.deterministic[0]),
                        s.iqm,
                        json.dumps(s.per_seed),
                    ]
                )
        return buf.getvalue()

    def to_latex(self) -> str:
        head = [_tex(h) for h in self.header()]
        spec = "l" * (3 if self.per_env else 2) + "c" * len(self.metrics)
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
            cells.append(_tex(self._size(row)))
            for name in self.metrics:
                cells.append(_tex(self._cell(row.cells[name], self._digits(name))))
            lines.append(" & ".join(cells) + " \\\\")
        lines += ["\\bottomrule", "\\end{tabular}", f"\\\\[2pt]{{\\footnotesize {_tex(self.caption())}}}"]
        lines += ["\\end{table}"]
        return "\n".join(lines) + "\n"

    def to_rich(self) -> RichTable:
        from rich.table import Table as RichTable

        table = RichTable(title=self.title, caption=self.caption(), caption_justify="left")
        for col in self.header():
            table.add_column(col, justify="left" if col in ("configuration", "env") else "right")
        for row in self.rows:
            cells = [row.configuration] + ([row.env] if self.per_env else []) + [self._size(row)]
            for name in self.metrics:
                cells.append(self._cell(row.cells[name], self._digits(name)))
            table.add_row(*cells)
        return table

    def as_json(self) -> dict[str, Any]:
        return {
            "title": self.title,
            "experiment": self.experiment,
            "metrics": self.metrics,
            "per_env": self.per_env,
            "envs": self.envs,
            "provenance": None if self.provenance is None else self.provenance.as_json(),
            "rows": [
                {
                    "configuration": r.configuration,
                    "env": r.env,
                    "seeds": list(r.seeds),
                    "cells": {
                        k: {
                            "mean": v.mean,
                            "ci": [v.ci_low, v.ci_high],
                            "level": v.estimate.level,
                            "seeds_x_tasks": v.estimate.size(),
                            "iqm": v.iqm,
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
        ("×", "$\\times$"),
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
        groups = [[e] for e in envs] if report.per_env else [envs]
        for group in groups:
            cells: dict[str, Summary] = {}
            present: tuple[int, ...] = ()
            for name in report.metrics:
                sample, present = sample_of(mine, group, name, lambda s: True)
                cells[name] = summarize(
                    sample, resamples=report.bootstrap, level=report.ci, seed=report.bootstrap_seed
                )
            if present:
                rows.append(TableRow(label, group[0] if report.per_env else "all", cells, present))
    return Table(title, experiment, list(report.metrics), report.per_env, report.ci, rows, envs, list(sets))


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
    table = build_table(sets, report, title=layout.title, experiment=layout.tracking)
    table.provenance = of_sets(store, sets)
    return table
