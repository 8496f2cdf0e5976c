"""Which code produced a report: the commits of the runs behind a table, figure or claim.

Every training and evaluation run records the commit it started at and whether the tree
was dirty (``prsa.git_commit``, ``prsa.git_dirty``); a resumed run adds the commit of each
resume (``prsa.resume_commits``). A run reused from another experiment (``policy_from``)
counts with the training run whose policy it took. A report is *clean* when all its runs
come from one commit, none from a dirty tree, none from more than one commit and none of
unknown origin (runs made before evaluations recorded their commit).

The summary is printed under every table, figure and claim, so a reader sees at once
whether one commit of the repository produced what they are looking at.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from prsa_cli.tracking import tags as t
from prsa_cli.tracking.records import RunRecord, TrainRun

if TYPE_CHECKING:
    from prsa_cli.tracking.store import Store

UNKNOWN = "unknown"
SHORT = 7  # hex digits of a commit shown in text (the JSON keeps all 40)
LISTED = 3  # run ids quoted in text per flag (the JSON lists all)
MAX_REUSE_CHAIN = 8  # policy_from links followed from a reused run to the run that trained


@dataclass(frozen=True)
class RunCode:
    """The code one run ran: the commit it started at, then each resume's."""

    run_id: str  # where it was first recorded (an imported run's prsa.bundle.origin_run)
    role: str  # "training" or "evaluation"
    commits: tuple[str, ...]
    dirty: bool | None  # True: some part ran from a modified tree; None: not recorded
    source_missing: bool = False  # a reused run whose training run is not in the store

    @property
    def mixed(self) -> bool:
        return len(set(self.commits)) > 1

    @property
    def unknown(self) -> bool:
        return UNKNOWN in self.commits or self.dirty is None


def origin_id(run: RunRecord) -> str:
    """The run's id where it was first recorded: the same in every store it is imported into."""
    return run.tags.get(t.BUNDLE_ORIGIN, run.run_id)


def run_code(run: RunRecord, role: str) -> RunCode:
    first = run.git_commit or UNKNOWN
    resumes = [(str(c) or UNKNOWN, d) for c, d in json.loads(run.tags.get(t.RESUME_COMMITS, "[]"))]
    flags = [run.git_dirty, *(d if isinstance(d, bool) else None for _, d in resumes)]
    dirty = True if any(f is True for f in flags) else (None if any(f is None for f in flags) else False)
    return RunCode(origin_id(run), role, (first, *(c for c, _ in resumes)), dirty)


@dataclass(frozen=True)
class Provenance:
    """The code behind a report, run by run."""

    runs: tuple[RunCode, ...]

    def commits(self) -> dict[str, int]:
        """commit -> runs that ran it (a run resumed at another commit counts under both)."""
        counts: Counter[str] = Counter()
        for run in self.runs:
            counts.update(set(run.commits))
        return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))

    @property
    def dirty(self) -> list[RunCode]:
        return [r for r in self.runs if r.dirty is True]

    @property
    def mixed(self) -> list[RunCode]:
        return [r for r in self.runs if r.mixed]

    @property
    def unknown(self) -> list[RunCode]:
        return [r for r in self.runs if r.unknown and not r.source_missing]

    @property
    def missing(self) -> list[RunCode]:
        return [r for r in self.runs if r.source_missing]

    @property
    def clean(self) -> bool:
        return len(self.commits()) == 1 and not (self.dirty or self.mixed or self.unknown or self.missing)

    def text(self) -> str:
        roles = Counter(r.role for r in self.runs)
        what = " and ".join(f"{n} {role}" for role, n in sorted(roles.items())) or "no"
        commits = self.commits()
        named = ", ".join(f"{c[:SHORT]} ({n})" for c, n in commits.items())
        head = f"Provenance: {what} run(s), from {len(commits)} commit(s): {named or 'none'}"
        if self.clean:
            return f"{head}; clean (one commit, no dirty tree)."
        flags = [
            f"{len(found)} {why} ({_ids(found)})"
            for found, why in (
                (self.dirty, "from a dirty tree"),
                (self.mixed, "ran at more than one commit (resumed)"),
                (self.unknown, "of unrecorded origin"),
                (self.missing, "reused a policy whose training run is not in the store"),
            )
            if found
        ]
        if len(commits) > 1:
            flags.insert(0, "more than one commit")
        return f"{head}. FLAGGED: {'; '.join(flags)}."

    def as_json(self) -> dict[str, Any]:
        return {
            "clean": self.clean,
            "commits": self.commits(),
            "dirty_runs": [r.run_id for r in self.dirty],
            "multi_commit_runs": [r.run_id for r in self.mixed],
            "unknown_runs": [r.run_id for r in self.unknown],
            "missing_source_runs": [r.run_id for r in self.missing],
            "runs": len(self.runs),
        }


def _ids(found: list[RunCode]) -> str:
    shown = ", ".join(r.run_id[:8] for r in found[:LISTED])
    return shown + (f", … {len(found) - LISTED} more" if len(found) > LISTED else "")


def provenance_of(
    store: Store,
    train_runs: Iterable[str],
    eval_runs: Iterable[str],
    cache: dict[str, RunRecord | None] | None = None,
) -> Provenance:
    """The code behind the given training and evaluation runs (ids in ``store``).

    A reused training run stands for the run whose policy it took, looked up by its
    original id (an imported copy keeps that id as ``prsa.bundle.origin_run``); when that
    run is not in the store, the reused run itself is reported, with an unknown commit.
    ``cache`` keeps the runs looked up, for several reports from one store.
    """
    from prsa_cli.tracking import runs

    known = {} if cache is None else cache

    def run_by_origin(_: Store, run_id: str) -> RunRecord | None:
        if run_id not in known:
            known[run_id] = runs.run_by_origin(store, run_id)
        return known[run_id]

    out: dict[str, RunCode] = {}
    for run_id in dict.fromkeys(eval_runs):
        found = run_by_origin(store, run_id)
        if found is not None:
            out[found.run_id] = run_code(found, "evaluation")
    for run_id in dict.fromkeys(train_runs):
        found = run_by_origin(store, run_id)
        if found is None:
            continue
        trained: RunRecord | None = found
        for _ in range(MAX_REUSE_CHAIN):  # a reused run may have taken a reused run's policy
            if not (isinstance(trained, TrainRun) and trained.reused and trained.tags.get(t.POLICY_FROM)):
                break
            trained = run_by_origin(store, trained.tags[t.POLICY_FROM])
        if trained is None:
            out[found.run_id] = RunCode(origin_id(found), "training", (UNKNOWN,), None, source_missing=True)
        else:
            out[trained.run_id] = run_code(trained, "training")
    return Provenance(tuple(out.values()))


def of_sets(store: Store, sets: Iterable[Any]) -> Provenance:
    """The provenance of evaluated record sets (:class:`~prsa_cli.reporting.eval_sets.EvalSet`)."""
    chosen = list(sets)
    return provenance_of(store, (s.train_run for s in chosen), (s.eval_run for s in chosen))
