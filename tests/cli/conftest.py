"""Fixtures for the CLI tests: an isolated run store and tiny specs.

Every test that may touch a store points ``PRSA_RUNS_DIR`` at a temporary folder and
unsets ``MLFLOW_TRACKING_URI``, so the project's own ``runs/`` is never written.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# A few hundred steps: the pipeline in seconds. One learned configuration and one planner.
TINY_SPEC = """
version = 1

[experiments.tiny]
description = "tiny pipeline test"
seeds = [0, 1]
env = { world = "train", max_episode_steps = 80 }
evaluation = { envs = ["train", "senv0"], episodes = 3 }
report = { metrics = ["SR", "CR", "LR", "MNR", "MNS"], per_env = true, bootstrap = 200 }

[experiments.tiny.algorithm]
kind = "irsac"
actor_hidden = [32, 32]
critic_hidden = [32, 32]
batch_size = 32
learning_starts = 100
icm_feature_hidden = [32]
icm_feature_dim = 16
icm_inverse_hidden = 32
icm_forward_hidden = 32
log_every = 50

[experiments.tiny.training]
total_steps = 300
eval_every = 150
eval_envs = ["train"]
eval_episodes = 2
checkpoint_every = 150
milestones = [150]

[[experiments.tiny.configurations]]
name = "irsac"
label = "IRSAC"

[[experiments.tiny.configurations]]
name = "apf"
label = "APF"
algorithm = { kind = "apf" }
"""

# Env steps only (no gradient update before learning_starts): thousands of steps per second.
FAST_SPEC = """
version = 1

[experiments.fast]
seeds = [0]
env = {{ world = "train", max_episode_steps = 100 }}
evaluation = {{ envs = ["train"], episodes = 2 }}
training = {{ total_steps = {steps}, eval_every = 0, checkpoint_every = {checkpoint_every}, milestones = [] }}

[experiments.fast.algorithm]
kind = "sac"
actor_hidden = [16]
critic_hidden = [16]
batch_size = 16
learning_starts = {steps}
buffer_size = 5000
"""


def _memory_tmp() -> Path | None:
    """A tmpfs folder (``/dev/shm``) when there is one: SQLite's fsyncs cost nothing there.

    On a busy disk each MLflow write transaction waits for an fsync (milliseconds each), which
    made these tests several times slower; the behaviour under test does not depend on it.
    """
    shm = Path("/dev/shm")
    if shm.is_dir() and os.access(shm, os.W_OK):
        return shm
    return None


@pytest.fixture
def fast_tmp(tmp_path: Path) -> Iterator[Path]:
    """A temporary folder on tmpfs if available (else ``tmp_path``), removed afterwards."""
    import shutil
    import tempfile

    base = _memory_tmp()
    if base is None:
        yield tmp_path
        return
    folder = Path(tempfile.mkdtemp(prefix="prsa-test-", dir=base))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def store_dir(fast_tmp: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """An empty, isolated runs folder (``PRSA_RUNS_DIR``); the cwd is a temporary folder too."""
    runs = fast_tmp / "runs"
    monkeypatch.setenv("PRSA_RUNS_DIR", str(runs))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    yield runs


@pytest.fixture
def tiny_spec(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SPEC)
    return path


def fast_spec(tmp_path: Path, steps: int, checkpoint_every: int) -> Path:
    path = tmp_path / f"fast_{steps}.toml"
    path.write_text(FAST_SPEC.format(steps=steps, checkpoint_every=checkpoint_every))
    return path


def subprocess_env(runs: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env.update({"PRSA_RUNS_DIR": str(runs), "PYTHONUNBUFFERED": "1", **extra})
    return env


@pytest.fixture(scope="session")
def store_template(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A freshly migrated, empty MLflow SQLite store, made once per session.

    Creating an MLflow schema runs ~50 migrations with an fsync each (seconds to tens of
    seconds on a busy disk); tests that only need *a* store copy this file instead.
    """
    import shutil
    import subprocess
    import sys
    import tempfile

    base = _memory_tmp()
    folder = (
        Path(tempfile.mkdtemp(prefix="prsa-template-", dir=base)) if base else tmp_path_factory.mktemp("t")
    )
    code = "from prsa_cli.tracking.store import Store; Store.open(create=True)"
    try:
        subprocess.run([sys.executable, "-c", code], env=subprocess_env(folder), check=True, timeout=300)
        yield folder / "mlflow.db"
    finally:
        if base is not None:
            shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def seeded_store(store_dir: Path, store_template: Path) -> Path:
    """``store_dir`` holding an empty, already migrated store."""
    import shutil

    store_dir.mkdir(parents=True)
    shutil.copyfile(store_template, store_dir / "mlflow.db")
    return store_dir


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def mlflow_server(fast_tmp: Path, store_template: Path) -> Iterator[str]:
    tmp_path = fast_tmp
    db = tmp_path / "server.db"
    shutil.copyfile(store_template, db)  # an already migrated schema: the server starts in seconds
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mlflow",
            "server",
            "--backend-store-uri",
            f"sqlite:///{db}",
            "--artifacts-destination",
            str(tmp_path / "server-artifacts"),
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--workers",
            "1",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 180
        while True:
            try:
                with urllib.request.urlopen(f"{url}/health", timeout=2) as response:
                    if response.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("mlflow server did not start")
            time.sleep(0.5)
        yield url
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def invoke(*args: str, code: int = 0) -> str:
    """Run ``prsa ARGS`` in-process; check the exit code and that no traceback was shown."""
    from typer.testing import CliRunner

    from prsa_cli.cli.app import app

    result = CliRunner().invoke(app, list(args))
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.output
    return result.output


@contextlib.contextmanager
def tiny_project(folder: Path) -> Iterator[Path]:
    """``folder`` as the working directory and runs folder of a test module, with the tiny
    spec written there (its path is yielded); the environment is restored afterwards."""
    spec = folder / "tiny.toml"
    spec.write_text(TINY_SPEC)
    mp = pytest.MonkeyPatch()
    mp.setenv("PRSA_RUNS_DIR", str(folder / "runs"))
    mp.delenv("MLFLOW_TRACKING_URI", raising=False)
    mp.chdir(folder)
    try:
        yield spec
    finally:
        mp.undo()
