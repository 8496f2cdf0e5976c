"""Failures by kind: why the episodes of each (configuration, env) failed, from the evaluated sets.

Each failed episode counts once under its record's ``failure`` (time-out, give-up, collision,
oscillation; :func:`prsa_cli.env.metrics.failure_kind`). Records written before the field have
no kind: a collision still reads as one from its outcome, a "lost" episode counts as
``unclassified`` (it may have timed out or given up). Counts are summed over the seeds.
``prsa table N`` prints these below its table and writes ``<name>-failures.md`` / ``.csv``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.reporting.eval_sets import EvalSet, collect_eval_sets

if TYPE_CHECKING:
    from rich.table import Table as RichTable

KINDS: tuple[str, ...] = ("time-out", "give-up", "collision", "oscillation", "unclassified")
COLUMNS: tuple[str, ...] = ("configuration", "env", "seeds", "episodes", "success", *KINDS)


def kind_of(record: EpisodeRecord) -> str | None:
    """The failure kind a record counts under (None: a success)."""
    if record.outcome == "success":
        return None
    if record.failure is not None:
        return record.failure
    return "collision" if record.outcome == "collision" else "unclassified"


@dataclass
class FailureRow:
    """The episodes of one configuration in one env, over its seeds, by outcome and failure kind."""

    label: str
    env: str
    seeds: set[int] = field(default_factory=set)
    episodes: int = 0
    success: int = 0
    kinds: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))

    def cells(self) -> list[str]:
        counts = [str(self.kinds[k]) for k in KINDS]
        return [self.label, self.env, str(len(self.seeds)), str(self.episodes), str(self.success), *counts]

    def as_json(self) -> dict[str, object]:
        head = [self.label, self.env, len(self.seeds), self.episodes, self.success]
        return dict(zip(COLUMNS, head, strict=False)) | {k: self.kinds[k] for k in KINDS}


def failure_rows(sets: Sequence[EvalSet]) -> list[FailureRow]:
    """One row per (configuration, env), in the order of ``sets``."""
    rows: dict[tuple[int, str, str], FailureRow] = {}
    for s in sets:
        row = rows.setdefault((s.order, s.label, s.env), FailureRow(s.label, s.env))
        row.seeds.add(s.seed)
        for record in s.records:
            row.episodes += 1
            kind = kind_of(record)
            if kind is None:
                row.success += 1
            else:
                row.kinds[kind] += 1
    return list(rows.values())


def failures_markdown(rows: Sequence[FailureRow], title: str) -> str:
    """The rows as a Markdown table (counts of episodes, summed over seeds)."""
    lines = [f"# {title}: failures by kind", "", "| " + " | ".join(COLUMNS) + " |"]
    lines.append("|" + "|".join(["---", "---"] + ["---:"] * (len(COLUMNS) - 2)) + "|")
    lines += ["| " + " | ".join(r.cells()) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def failures_csv(rows: Sequence[FailureRow]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(r.cells() for r in rows)
    return buf.getvalue()


def failures_rich(rows: Sequence[FailureRow], title: str) -> RichTable:
    from rich.table import Table as RichTable

    view = RichTable(title=f"{title}: failures by kind (episodes, summed over seeds)")
    for col in COLUMNS:
        view.add_column(col, justify="left" if col in ("configuration", "env") else "right")
    for r in rows:
        view.add_row(*r.cells())
    return view


def write_failures(rows: Sequence[FailureRow], out_dir: Path, stem: str, title: str) -> list[Path]:
    """``<stem>-failures.md`` and ``.csv`` in ``out_dir``."""
    from prsa_cli.fileio import atomic_write

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix, text in ((".md", failures_markdown(rows, title)), (".csv", failures_csv(rows))):
        path = out_dir / f"{stem}-failures{suffix}"
        atomic_write(path, text)
        written.append(path)
    return written


def make_failures(
    which: str, *, spec_file: Path | None, out_dir: Path | None
) -> tuple[list[FailureRow], str, list[Path]]:
    """``prsa table WHICH``'s failures by kind: the rows, their title and the files written."""
    from prsa_cli.reporting.tables import resolve_layout
    from prsa_cli.tracking.store import Store, runs_dir

    layout = resolve_layout(which, spec_file)
    sets, _missing = collect_eval_sets(Store.open(create=False), layout.tracking, layout.positions)
    rows = failure_rows(sets)
    written = write_failures(rows, out_dir or runs_dir() / "reports", layout.name, layout.name)
    return rows, layout.name, written
