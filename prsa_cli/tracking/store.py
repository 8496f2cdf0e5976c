"""Where runs live, and opening the MLflow store safely.

The default store is embedded: a SQLite database ``runs/mlflow.db`` with artifacts
under ``runs/artifacts/<experiment>/``, where ``runs/`` is ``$PRSA_RUNS_DIR`` or
``./runs`` (relative to the working directory, like MLflow's own ``./mlruns``).
``MLFLOW_TRACKING_URI`` overrides the store, so a real ``mlflow server`` works the
same way.

MLflow 3 resolves a relative artifact location to an absolute one when the
experiment is created (``mlflow.utils.uri.resolve_uri_if_local``), so the database
holds absolute paths. prsa additionally records each experiment's artifact location
relative to the runs folder in the experiment tag ``prsa.artifact_location_rel`` and
falls back on it when the absolute path is gone, so a copied or moved project keeps
working with every ``prsa`` command.

A fresh SQLite file is created (and its schema migrated) under an exclusive file
lock, and experiments are created under the same lock, so two trainings started at
once on a fresh store never race on the schema or on an experiment name.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote, urlparse

from prsa_cli.errors import NotFoundError, PrsaError

if TYPE_CHECKING:
    from mlflow.entities import Experiment, Run
    from mlflow.tracking import MlflowClient

    from prsa_cli.tracking.records import RunRecord

RUNS_DIR_ENV = "PRSA_RUNS_DIR"
TRACKING_URI_ENV = "MLFLOW_TRACKING_URI"
ARTIFACT_REL_TAG = "prsa.artifact_location_rel"
PRSA_EXPERIMENT_TAG = "prsa.experiment"
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"


def runs_page_url(experiment_id: str, ui: str | None = None) -> str:
    """The MLflow UI page of an experiment's runs table.

    MLflow 3 opens an experiment in its GenAI view unless the URL asks for the machine
    learning one (the ``mlflow.experimentKind`` tag alone does not switch it). ``ui`` is the
    UI's address: the tracking server's for an ``http(s)`` store, else where ``mlflow ui``
    serves by default (the README's command).
    """
    uri = tracking_uri()
    base = ui or (uri.rstrip("/") if uri.startswith(("http://", "https://")) else "http://127.0.0.1:5000")
    return f"{base}/#/experiments/{experiment_id}?workflowType=machine_learning"


class TrackingError(PrsaError):
    """The tracking store cannot be reached or used (exit 1)."""

    exit_code = 1


def runs_dir() -> Path:
    """The folder of the embedded store and of local training state (absolute)."""
    raw = os.environ.get(RUNS_DIR_ENV)
    path = Path(raw).expanduser() if raw else Path.cwd() / "runs"
    return path.resolve()


def local_dir(run_id: str) -> Path:
    """Local state of one run (rolling checkpoints with the replay buffer); never uploaded."""
    return runs_dir() / "local" / run_id


def default_tracking_uri() -> str:
    return f"sqlite:///{runs_dir() / 'mlflow.db'}"


def tracking_uri() -> str:
    """``$MLFLOW_TRACKING_URI`` if set, else the embedded SQLite store."""
    return os.environ.get(TRACKING_URI_ENV) or default_tracking_uri()


def sqlite_path(uri: str) -> Path | None:
    """The database file of a ``sqlite:///`` URI, else ``None``."""
    if not uri.startswith("sqlite:///"):
        return None
    return Path(unquote(uri[len("sqlite:///") :])).expanduser().resolve()


def is_embedded(uri: str) -> bool:
    return sqlite_path(uri) is not None


@contextlib.contextmanager
def store_lock(uri: str) -> Iterator[None]:
    """Exclusive inter-process lock around store creation (a no-op for servers)."""
    db = sqlite_path(uri)
    if db is None:
        yield
        return
    db.parent.mkdir(parents=True, exist_ok=True)
    with (db.parent / ".store.lock").open("a") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def _quiet_mlflow() -> None:
    """Keep MLflow's INFO chatter (alembic migrations) and long HTTP retries out of the CLI."""
    import logging

    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "30")
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")  # keeps --json output clean
    for name in ("alembic", "mlflow", "mlflow.store.db.utils"):
        logging.getLogger(name).setLevel(logging.WARNING)


def _friendly(exc: Exception, uri: str) -> TrackingError:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return TrackingError(
        f"the tracking store {uri} cannot be used: {text}. Fix: check MLFLOW_TRACKING_URI "
        f"(unset it to use the embedded store under {runs_dir()}) and that the server is running."
    )


@dataclass
class Store:
    """An opened tracking store."""

    uri: str
    client: MlflowClient

    @classmethod
    def open(cls, *, create: bool) -> Store:
        """Open the store. With ``create=False`` a missing embedded store is an error, not a new file."""
        uri = tracking_uri()
        db = sqlite_path(uri)
        if not create and db is not None and not db.exists():
            raise NotFoundError(
                f"no runs yet: the tracking store {db} does not exist. Fix: train something first "
                f"(prsa train experiments.toml --exp quickstart), or point MLFLOW_TRACKING_URI or "
                f"{RUNS_DIR_ENV} at an existing store."
            )
        _quiet_mlflow()
        from mlflow.tracking import MlflowClient

        try:
            with store_lock(uri):
                client = MlflowClient(tracking_uri=uri)
                client.search_experiments(max_results=1)  # creates and migrates a fresh SQLite file
        except PrsaError:
            raise
        except Exception as exc:  # any driver or HTTP error: the store is unusable
            raise _friendly(exc, uri) from None
        return cls(uri=uri, client=client)

    def ensure_experiment(self, name: str) -> str:
        """The id of experiment ``name``, created (under the store lock) if missing."""
        try:
            with store_lock(self.uri):
                found = self.client.get_experiment_by_name(name)
                if found is not None:
                    if found.lifecycle_stage == "deleted":
                        self.client.restore_experiment(found.experiment_id)
                    if found.tags.get(EXPERIMENT_KIND_TAG) is None:  # made by an older prsa
                        self.client.set_experiment_tag(
                            found.experiment_id, EXPERIMENT_KIND_TAG, EXPERIMENT_KIND
                        )
                    return str(found.experiment_id)
                location: str | None = None
                # the kind makes MLflow (and other tools) treat it as model training, not GenAI
                tags = {PRSA_EXPERIMENT_TAG: name, EXPERIMENT_KIND_TAG: EXPERIMENT_KIND}
                if is_embedded(self.uri):
                    rel = Path("artifacts") / _safe_name(name)
                    location = str(runs_dir() / rel)
                    tags[ARTIFACT_REL_TAG] = rel.as_posix()
                return str(self.client.create_experiment(name, artifact_location=location, tags=tags))
        except PrsaError:
            raise
        except Exception as exc:
            raise _friendly(exc, self.uri) from None

    def experiment(self, name: str) -> Experiment | None:
        found = self.client.get_experiment_by_name(name)
        if found is None or found.lifecycle_stage == "deleted":
            return None
        return found

    def prsa_experiments(self) -> list[Experiment]:
        """Experiments created by prsa (tagged), active ones only."""
        return [e for e in self.client.search_experiments() if PRSA_EXPERIMENT_TAG in e.tags]

    # ------------------------------------------------------------------ artifacts
    def artifact_dir(self, run: Run | RunRecord) -> Path | None:
        """Local folder of a run's artifacts, or ``None`` when they live on a server."""
        run_id, experiment_id, uri = _identity(run)
        parsed = urlparse(uri)
        if parsed.scheme not in ("", "file"):
            return None
        path = Path(unquote(parsed.path))
        if path.exists():
            return path
        experiment = self.client.get_experiment(experiment_id)
        rel = str(experiment.tags.get(ARTIFACT_REL_TAG, ""))
        if rel:  # the project moved: re-anchor on the runs folder
            return runs_dir() / rel / run_id / "artifacts"
        return path

    def fetch_artifact(self, run: Run | RunRecord, rel_path: str, cache: Path | None = None) -> Path | None:
        """A local path to artifact ``rel_path`` of ``run``, downloading it if needed; ``None`` if absent."""
        local = self.artifact_dir(run)
        if local is not None:
            target = local / rel_path
            return target if target.exists() else None
        dst = cache or Path(tempfile.mkdtemp(prefix="prsa-artifacts-"))
        try:
            return Path(str(self.client.download_artifacts(_identity(run)[0], rel_path, str(dst))))
        except Exception:  # absent on the server
            return None

    def list_artifacts(self, run: Run | RunRecord, rel_path: str | None = None) -> list[str]:
        """Paths of the files directly under ``rel_path`` (relative to the artifact root)."""
        local = self.artifact_dir(run)
        if local is not None:
            base = local / rel_path if rel_path else local
            if not base.is_dir():
                return []
            return sorted(str(p.relative_to(local).as_posix()) for p in base.iterdir())
        try:
            return sorted(f.path for f in self.client.list_artifacts(_identity(run)[0], rel_path))
        except Exception:
            return []


def _identity(run: Run | RunRecord) -> tuple[str, str, str]:
    """(run id, experiment id, artifact URI) of an MLflow run or a prsa run record."""
    from prsa_cli.tracking.records import RunRecord

    if isinstance(run, RunRecord):
        return run.run_id, run.experiment_id, run.artifact_uri
    return str(run.info.run_id), str(run.info.experiment_id), str(run.info.artifact_uri or "")


def _safe_name(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name) or "experiment"


def describe_store(uri: str | None = None) -> dict[str, Any]:
    uri = uri or tracking_uri()
    return {"tracking_uri": uri, "runs_dir": str(runs_dir()), "embedded": is_embedded(uri)}
