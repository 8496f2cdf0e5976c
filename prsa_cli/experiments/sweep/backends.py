"""Where ``prsa sweep`` jobs run: a local pool of spawned processes, or a Ray cluster.

Both run :func:`prsa_cli.experiments.sweep.run_job` and tell the driver, per job, one of:
:class:`Finished` (the worker reported an outcome), :class:`Died` (the worker process or
its node is gone: the driver may retry) or :class:`Cancelled` (stopped on request).

Local. ``slots`` long-lived worker processes, started with the ``spawn`` method (a fresh
interpreter: no forked MLflow or torch threads) and each fed one job at a time through
its own pipe. ``concurrent.futures.ProcessPoolExecutor`` is not used because one dead
worker breaks the whole pool and fails every running job; here a dead worker fails only
its own job and is replaced. A worker that sits between jobs keeps torch imported.

Ray. Jobs are plain ``ray.remote`` tasks with ``num_cpus`` (and ``num_gpus``) and
``max_retries=0``: the driver does the retrying, so a retry resumes from the checkpoint
instead of starting over. Without ``--address`` a throwaway single-node instance starts
with every listening socket on 127.0.0.1, and stops with the sweep.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from prsa_cli.errors import InputError
from prsa_cli.experiments.sweep.jobs import Job, JobOutcome, machine_cpus, run_job
from prsa_cli.tracking.tags import RunStatus

if TYPE_CHECKING:
    from multiprocessing.connection import Connection
    from multiprocessing.process import BaseProcess

    from prsa_cli.experiments.sweep.jobs import SweepOptions


@dataclass(frozen=True)
class Finished:
    outcome: JobOutcome


@dataclass(frozen=True)
class Died:
    reason: str


@dataclass(frozen=True)
class Cancelled:
    reason: str


Event = Finished | Died | Cancelled


class Backend(Protocol):
    """What the sweep driver needs from a place to run jobs."""

    slots: int  # jobs it runs at once

    def describe(self) -> str: ...
    def check_store(self, tracking_uri: str) -> None: ...
    def submit(self, ticket: int, job: Job) -> None: ...
    def wait(self, timeout: float) -> list[tuple[int, Event]]: ...
    def interrupt(self) -> None: ...  # running jobs: checkpoint and stop (KILLED)
    def kill(self) -> None: ...  # running jobs: stop now
    def close(self) -> None: ...


def open_backend(options: SweepOptions, cpus_per_job: int, *, slots_needed: int) -> Backend:
    if options.backend == "ray":
        return RayBackend(options, cpus_per_job, slots_needed)
    return LocalBackend(local_slots(options, cpus_per_job, slots_needed), cpus_per_job, machine_cpus())


def local_slots(options: SweepOptions, cpus_per_job: int, slots_needed: int) -> int:
    """Worker processes of the local pool: ``--max-parallel``, else CPUs // CPUs per job."""
    slots = options.max_parallel or max(1, machine_cpus() // cpus_per_job)
    return min(slots, max(slots_needed, 1))


# =========================================================================== local
_stop_requested = threading.Event()


def _on_signal(_signum: int, _frame: object) -> None:
    _stop_requested.set()


def _worker_main(conn: Connection) -> None:
    """A pool worker: run the jobs the driver sends until it sends ``None``."""
    # Ctrl-C reaches every process of the terminal's group. Between jobs and while a job
    # sets up, only note it; during training the runner's own handler checkpoints and stops.
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):  # the driver is gone
            return
        if job is None:
            return
        _stop_requested.clear()
        conn.send(run_job(job, _stop_requested.is_set))


@dataclass
class _Worker:
    process: BaseProcess
    conn: Connection
    ticket: int | None = None


class LocalBackend:
    """``slots`` spawned worker processes on this machine."""

    def __init__(self, slots: int, cpus_per_job: int, cpus: int) -> None:
        import multiprocessing

        self.slots = slots
        self.cpus_per_job = cpus_per_job
        self.cpus = cpus
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []

    def describe(self) -> str:
        return (
            f"the local pool ({self.slots} worker process(es) × {self.cpus_per_job} CPU(s), "
            f"{self.cpus} CPU(s) here)"
        )

    def check_store(self, tracking_uri: str) -> None:
        """Any store works on one machine."""

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_worker_main, args=(child,), name="prsa-sweep-worker", daemon=True)
        process.start()
        child.close()
        worker = _Worker(process, parent)
        self._workers.append(worker)
        return worker

    def submit(self, ticket: int, job: Job) -> None:
        idle = [w for w in self._workers if w.ticket is None and w.process.is_alive()]
        worker = idle[0] if idle else self._spawn()
        worker.ticket = ticket
        worker.conn.send(job)

    def wait(self, timeout: float) -> list[tuple[int, Event]]:
        from multiprocessing.connection import wait

        busy = [w for w in self._workers if w.ticket is not None]
        if not busy:
            return []
        wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout)
        events: list[tuple[int, Event]] = []
        for w in busy:
            assert w.ticket is not None
            outcome: JobOutcome | None = None
            dead = not w.process.is_alive()
            try:
                # a worker sends its outcome before it could exit, so after an exit the pipe holds it
                if w.conn.poll():
                    outcome = w.conn.recv()
            except (EOFError, OSError):
                dead = True
            if outcome is not None:
                events.append((w.ticket, Finished(outcome)))
                w.ticket = None
            elif dead:
                w.process.join(5)
                code = w.process.exitcode
                how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                events.append((w.ticket, Died(f"worker process {w.process.pid} died ({how})")))
                w.conn.close()
                self._workers.remove(w)
        return events

    def _signal_busy(self, sig: int) -> None:
        for w in self._workers:
            if w.ticket is not None and w.process.pid is not None and w.process.is_alive():
                with contextlib.suppress(ProcessLookupError):
                    os.kill(w.process.pid, sig)

    def interrupt(self) -> None:
        self._signal_busy(signal.SIGINT)

    def kill(self) -> None:
        self._signal_busy(signal.SIGKILL)

    def close(self) -> None:
        """Stop the workers; a job still running (the driver failed) is asked to checkpoint first."""
        busy = any(w.ticket is not None for w in self._workers)
        if busy:
            self.interrupt()
        for w in self._workers:
            with contextlib.suppress(OSError):
                w.conn.send(None)
        for w in self._workers:
            w.process.join(120 if busy else 30)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(5)
            w.conn.close()
        self._workers.clear()


# =========================================================================== ray
# Keep every socket of a throwaway local instance on the loopback interface. Ray resolves
# "127.0.0.1" to the machine's routable address unless it believes multi-node clusters are
# off; this variable (read once, when ray is imported) is how it is told so.
_RAY_LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def _import_ray(local: bool) -> Any:
    if local:
        os.environ.setdefault(_RAY_LOOPBACK_ENV, "0")
    try:
        import ray
    except ModuleNotFoundError:
        raise InputError(
            "--backend ray needs Ray, an optional extra. Fix: pip install 'prsa[ray]' (on every node "
            "of the cluster), or use --backend local."
        ) from None
    return ray


class RayBackend:
    """Ray tasks on an existing cluster (``--address``) or on a local instance at 127.0.0.1."""

    def __init__(self, options: SweepOptions, cpus_per_job: int, slots_needed: int) -> None:
        address = options.address or os.environ.get("RAY_ADDRESS") or None  # Ray's own variable
        ray = _import_ray(local=address is None)
        self._ray = ray
        self._owned = False  # this sweep started the instance: stop it at the end
        self._connected = False  # this sweep connected: disconnect at the end
        quiet: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
        try:
            if ray.is_initialized():  # a test or a notebook connected already
                pass
            elif address is not None:
                ray.init(address=address, **quiet)
                self._connected = True
            else:
                ray.init(
                    num_cpus=machine_cpus(),
                    include_dashboard=False,
                    _node_ip_address="127.0.0.1",
                    **quiet,
                )
                self._owned = self._connected = True
        except (ConnectionError, ValueError, RuntimeError) as exc:
            where = address or "a local instance"
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise InputError(
                f"cannot connect to the Ray cluster at {where}: {first}. Fix: check the address"
                " (ray status on the head node prints it) and the authentication token (docs/sweep.md)."
            ) from None
        cluster_cpus = int(ray.cluster_resources().get("CPU", 0))
        if cluster_cpus < cpus_per_job:
            self.close()
            raise InputError(
                f"the Ray cluster has {cluster_cpus} CPU(s), fewer than --cpus-per-job {cpus_per_job}."
            )
        self.slots = options.max_parallel or max(1, cluster_cpus // cpus_per_job)
        self.slots = min(self.slots, max(slots_needed, 1))
        self.cpus_per_job = cpus_per_job
        self.cluster_cpus = cluster_cpus
        self.address = address or "a local Ray instance on 127.0.0.1"
        self._task = ray.remote(run_job).options(
            num_cpus=cpus_per_job, num_gpus=options.gpus_per_job, max_retries=0, name="prsa-sweep-job"
        )
        self._refs: dict[Any, int] = {}

    def describe(self) -> str:
        return (
            f"Ray ({self.address}: {self.cluster_cpus} CPU(s); {self.slots} job(s) at once × "
            f"{self.cpus_per_job} CPU(s))"
        )

    def check_store(self, tracking_uri: str) -> None:
        """Refuse a store the workers cannot reach: a SQLite file, or a server at localhost.

        Both work on a one-machine cluster only; SQLite does not work over a network file system.
        """
        from urllib.parse import urlparse

        from prsa_cli.tracking.store import is_embedded

        here = socket.gethostname()
        others = sorted(
            {str(n.get("NodeManagerHostname", "?")) for n in self._ray.nodes() if n.get("Alive")} - {here}
        )
        if not others:
            return
        host = urlparse(tracking_uri).hostname or ""
        if host in ("localhost", "127.0.0.1", "::1"):
            raise InputError(
                f"MLFLOW_TRACKING_URI is {tracking_uri}, but the Ray cluster has nodes on other machines "
                f"({', '.join(others)}), where {host} is not this machine. Fix: give the tracking server's "
                "address as the workers reach it (a private network address, never a public one)."
            )
        if is_embedded(tracking_uri):
            raise InputError(
                f"the tracking store is the embedded SQLite file {tracking_uri}, but the Ray cluster has "
                f"nodes on other machines ({', '.join(others)}); SQLite does not work over a network. "
                "Fix: run `mlflow server` on a machine every node reaches and set "
                "MLFLOW_TRACKING_URI=http://HOST:PORT on the driver (docs/sweep.md)."
            )

    def submit(self, ticket: int, job: Job) -> None:
        self._refs[self._task.remote(job)] = ticket

    def wait(self, timeout: float) -> list[tuple[int, Event]]:
        ray = self._ray
        exc = ray.exceptions
        if not self._refs:
            return []
        ready, _ = ray.wait(list(self._refs), num_returns=len(self._refs), timeout=timeout, fetch_local=True)
        died = (
            exc.WorkerCrashedError,
            exc.NodeDiedError,
            exc.LocalRayletDiedError,
            exc.ObjectLostError,
            exc.OwnerDiedError,
            exc.OutOfMemoryError,
            exc.RaySystemError,
        )
        events: list[tuple[int, Event]] = []
        for ref in ready:
            ticket = self._refs.pop(ref)
            try:
                events.append((ticket, Finished(ray.get(ref))))
            except exc.TaskCancelledError:
                events.append((ticket, Cancelled("cancelled")))
            except died as err:
                events.append((ticket, Died(f"{type(err).__name__}: {str(err).strip().splitlines()[0]}")))
            except exc.RayError as err:  # e.g. prsa cannot be imported on that node: not worth a retry
                last = (str(err).strip().splitlines() or [""])[-1]
                failed = JobOutcome("", RunStatus.FAILED, None, 0, None, f"{type(err).__name__}: {last}")
                events.append((ticket, Finished(failed)))
        return events

    def interrupt(self) -> None:
        # a KeyboardInterrupt in the task's main thread: the runner's SIGINT handler checkpoints
        for ref in self._refs:
            self._ray.cancel(ref, force=False)

    def kill(self) -> None:
        for ref in self._refs:
            self._ray.cancel(ref, force=True)

    def close(self) -> None:
        """Stop a local instance this sweep started; disconnect from a cluster (it keeps running)."""
        if self._connected and self._ray.is_initialized():
            self._ray.shutdown()
