"""What produced a run: git commit and dirty flag, package versions, host and process."""

from __future__ import annotations

import os
import platform
import socket
import subprocess
from importlib import metadata
from pathlib import Path

PACKAGES = ("prsa", "torch", "numpy", "gymnasium", "pymunk", "numba", "pydantic", "mlflow", "typer")


def git_state(start: Path | None = None) -> tuple[str, bool | None]:
    """``(commit, dirty)`` of the repository holding the prsa sources.

    Without git or a repository, ``$PRSA_GIT_COMMIT`` and ``$PRSA_GIT_DIRTY`` (``true`` /
    ``false``, set by the Docker build) or ``"unknown"`` and ``None``.
    """
    where = start or Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        # no git or no repository (a Docker image): the commit baked in at build time, if any
        dirty = {"true": True, "false": False}.get(os.environ.get("PRSA_GIT_DIRTY", "").strip().lower())
        return os.environ.get("PRSA_GIT_COMMIT", "unknown") or "unknown", dirty
    return commit or "unknown", bool(status.strip())


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def hostname() -> str:
    return socket.gethostname()


def cpu_model() -> str:
    """The CPU's model name (Linux ``/proc/cpuinfo``; else what :mod:`platform` knows): speeds
    measured on two machines are only comparable with it recorded."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def process_start_ticks(pid: int) -> str | None:
    """Start time of process ``pid`` in clock ticks since boot (Linux), ``None`` if it is gone.

    Stored with the pid so a recycled pid is never mistaken for the training process.
    """
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # the command name (field 2) may contain spaces; fields after the closing paren are fixed
    fields = stat.rsplit(")", 1)[1].split()
    if not fields or fields[0] in ("Z", "X"):  # a zombie has exited already
        return None
    return fields[19] if len(fields) > 19 else None


def process_alive(pid: int, start_ticks: str | None) -> bool:
    if pid <= 0:
        return False
    current = process_start_ticks(pid)
    if current is None:
        if Path("/proc/self/stat").exists():
            return False
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return start_ticks is None  # no /proc: trust the pid
    return start_ticks is None or current == start_ticks
