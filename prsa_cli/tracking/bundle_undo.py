"""An import writes all of its runs or none: what it wrote is taken back if a write fails.

Every bundle is checked whole before the first write (:mod:`.bundle_read`), so a write
fails only on the store's side (a full disk, a server gone, a rule of a newer MLflow).
Then :class:`Undo` puts the store back:

- the embedded store: the SQLite file is copied before the first write (under a shared
  lock, so no writer commits half-way through the copy) and copied back, under an
  exclusive lock, so the database is byte-identical to before; the folders the import
  created (the runs' artifacts and local checkpoints, and any experiment folder it made)
  are removed. The copy goes back only if no other process wrote to the store meanwhile
  (every row but the import's own is compared): a training that logged a metric during
  the import keeps it, and the import's runs are deleted instead.
- a tracking server (or that fallback): the runs the import created, and the experiments
  it created, are deleted through MLflow (MLflow keeps deleted runs until ``mlflow gc``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import sqlite3
import tempfile
from pathlib import Path
from types import TracebackType
from urllib.parse import unquote, urlparse

from prsa_cli.tracking.store import Store, sqlite_path

_LOCK_TIMEOUT_S = 60.0  # [s] wait for other connections to let go of the database


class Undo:
    """Records what an import creates; :meth:`rollback` takes it back (see the module docstring)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self.runs: list[str] = []
        self.experiments_created: list[str] = []
        self.experiments_touched: set[str] = set()
        self._own_paths: list[Path] = []  # folders of the import's runs: always its own
        self._new_paths: list[Path] = []  # folders above them that did not exist before
        self._scratch = tempfile.TemporaryDirectory(prefix="prsa-import-undo-")
        self._db = sqlite_path(store.uri)
        self._snapshot = _snapshot(self._db, Path(self._scratch.name)) if self._db else None

    def __enter__(self) -> Undo:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._scratch.cleanup()

    # ------------------------------------------------------------------ recording
    def experiment(self, experiment_id: str, created: bool) -> None:
        self.experiments_touched.add(experiment_id)
        if created:
            self.experiments_created.append(experiment_id)

    def run(self, run_id: str, artifact_uri: str) -> None:
        """A run the import created (before anything is written under it)."""
        self.runs.append(run_id)
        parsed = urlparse(artifact_uri)
        if parsed.scheme in ("", "file"):
            self.folder(Path(unquote(parsed.path)).parent)  # <experiment folder>/<run id>

    def folder(self, path: Path) -> None:
        """A folder the import is about to create (with any missing folders above it)."""
        self._own_paths.append(path)
        top = path
        while not top.parent.exists() and top.parent != top:
            top = top.parent
        if not top.exists() and top != path:
            self._new_paths.append(top)

    # ------------------------------------------------------------------ taking it back
    def rollback(self) -> str:
        """Take back everything recorded; returns what was done, for the error message."""
        restored = False
        if self._db is not None and self._snapshot is not None:
            with contextlib.suppress(sqlite3.Error, OSError):
                restored = _restore(self._db, self._snapshot, self.runs, self.experiments_touched)
        if not restored:
            self._delete_through_mlflow()
        for path in self._own_paths + (self._new_paths if restored else []):
            shutil.rmtree(path, ignore_errors=True)
        if restored:
            return "the store was restored to its state before the import"
        return (
            f"the {len(self.runs)} run(s) it had created were deleted again "
            "(MLflow keeps deleted runs until mlflow gc)"
        )

    def _delete_through_mlflow(self) -> None:
        for run_id in self.runs:
            with contextlib.suppress(Exception):  # best effort: the store may be what failed
                self.store.client.delete_run(run_id)
        for experiment_id in self.experiments_created:
            with contextlib.suppress(Exception):
                self.store.client.delete_experiment(experiment_id)


def _snapshot(db: Path, into: Path) -> Path | None:
    """A byte copy of the SQLite file, or ``None`` for a write-ahead-log database (whose state
    is not in the file alone)."""
    target = into / db.name
    conn = sqlite3.connect(db, timeout=_LOCK_TIMEOUT_S, isolation_level=None)
    try:
        if str(conn.execute("PRAGMA journal_mode").fetchone()[0]).lower() == "wal":
            return None
        conn.execute("BEGIN")
        conn.execute("SELECT count(*) FROM sqlite_master").fetchone()  # the shared lock: no commit now
        shutil.copyfile(db, target)
        conn.execute("ROLLBACK")
    finally:
        conn.close()
    return target


def _restore(db: Path, snapshot: Path, runs: list[str], experiments: set[str]) -> bool:
    """Copy ``snapshot`` back over ``db`` if every row but those of ``runs`` and ``experiments``
    is as it was; ``False`` (and nothing done) if another process wrote meanwhile."""
    live = sqlite3.connect(db, timeout=_LOCK_TIMEOUT_S, isolation_level=None)
    try:
        live.execute("BEGIN EXCLUSIVE")  # no other connection reads or writes until the bytes are back
        before = sqlite3.connect(f"file:{snapshot}?mode=ro", uri=True)
        try:
            same = _others_digest(live, runs, experiments) == _others_digest(before, runs, experiments)
        finally:
            before.close()
        if same:
            with snapshot.open("rb") as src, db.open("r+b") as dst:
                shutil.copyfileobj(src, dst)
                dst.truncate()
                dst.flush()
                os.fsync(dst.fileno())
        live.execute("ROLLBACK")
        return same
    finally:
        live.close()


def _others_digest(conn: sqlite3.Connection, runs: list[str], experiments: set[str]) -> str:
    """A digest of every row of the database except the import's own: rows of its runs, and
    of the experiments it created or touched (restored, tagged)."""
    digest = hashlib.sha256()
    tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
    for table in tables:
        if table == "sqlite_sequence":  # counters the import advanced; the copy puts them back
            continue
        columns = [r[1] for r in conn.execute(f'PRAGMA table_info("{table}")')]
        where, args = "", list[str]()
        if "run_uuid" in columns and runs:
            where, args = f"WHERE run_uuid NOT IN ({','.join('?' * len(runs))})", list(runs)
        elif table in ("experiments", "experiment_tags") and experiments:
            where, args = (
                f"WHERE experiment_id NOT IN ({','.join('?' * len(experiments))})",
                sorted(experiments),
            )
        order = ", ".join(str(i + 1) for i in range(len(columns)))
        digest.update(f"{table}\n".encode())
        for row in conn.execute(f'SELECT * FROM "{table}" {where} ORDER BY {order}', args):
            digest.update(repr(row).encode())
    return digest.hexdigest()
