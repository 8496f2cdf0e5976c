"""Asynchronous, batched metric logging for one MLflow run.

The training loop calls :meth:`RunLogger.log_metrics` (a queue put: microseconds)
and a background thread sends everything in ``MlflowClient.log_batch`` calls of at
most 1000 metrics, every ``flush_s`` seconds. The same thread refreshes the run's
heartbeat tag, which :mod:`prsa_cli.tracking.runs` reads to tell a live RUNNING run
from one whose process died (a "stale" run). No MLflow call ever happens per env step.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mlflow.entities import Metric
    from mlflow.tracking import MlflowClient

HEARTBEAT_TAG = "prsa.heartbeat"
MAX_BATCH = 1000  # MLflow's limit on metrics per log_batch call


class RunLogger:
    """Queue metrics and tags for a run; a daemon thread writes them in batches."""

    def __init__(
        self, client: MlflowClient, run_id: str, *, flush_s: float = 2.0, heartbeat_s: float = 10.0
    ) -> None:
        self.client = client
        self.run_id = run_id
        self.flush_s = flush_s
        self.heartbeat_s = heartbeat_s
        self._queue: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._stop = threading.Event()
        self._errors: list[str] = []
        self._last_heartbeat = 0.0
        self._thread = threading.Thread(target=self._loop, name=f"prsa-logger-{run_id[:8]}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ producer side
    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        """Queue metrics at ``step``; non-finite values are dropped (MLflow plots them badly)."""
        stamp = int(time.time() * 1000)
        for key, value in metrics.items():
            value = float(value)
            if math.isfinite(value):
                self._queue.put(("metric", (key, value, stamp, int(step))))

    def set_tags(self, tags: Mapping[str, str]) -> None:
        for key, value in tags.items():
            self._queue.put(("tag", (key, str(value))))

    def flush(self, timeout: float = 30.0) -> None:
        """Block until everything queued so far is written (or ``timeout`` passes)."""
        done = threading.Event()
        self._queue.put(("flush", done))
        done.wait(timeout)

    def close(self, timeout: float = 60.0) -> list[str]:
        """Write what is queued, stop the thread; returns the write errors seen (if any)."""
        self._stop.set()
        self._queue.put(("stop", None))
        self._thread.join(timeout)
        return list(self._errors)

    # ------------------------------------------------------------------ consumer side
    def _loop(self) -> None:
        from mlflow.entities import Metric, RunTag

        metrics: list[Metric] = []
        tags: dict[str, str] = {}
        last_flush = time.monotonic()
        waiters: list[threading.Event] = []
        running = True
        while running:
            try:
                kind, payload = self._queue.get(timeout=0.2)
            except queue.Empty:
                kind, payload = "tick", None
            if kind == "metric":
                key, value, stamp, step = payload
                metrics.append(Metric(key, value, stamp, step))
            elif kind == "tag":
                tags[payload[0]] = payload[1]
            elif kind == "flush":
                waiters.append(payload)
            elif kind == "stop":
                running = False
            now = time.monotonic()
            if now - self._last_heartbeat >= self.heartbeat_s:
                tags[HEARTBEAT_TAG] = f"{time.time():.3f}"
                self._last_heartbeat = now
            due = now - last_flush >= self.flush_s or len(metrics) >= MAX_BATCH
            if (due or waiters or not running) and (metrics or tags):
                self._write(metrics, [RunTag(k, v) for k, v in tags.items()])
                metrics, tags = [], {}
                last_flush = now
            for event in waiters:
                event.set()
            waiters = []

    def _write(self, metrics: list[Metric], tags: list[Any]) -> None:
        for start in range(0, max(len(metrics), 1), MAX_BATCH):
            chunk = metrics[start : start + MAX_BATCH]
            chunk_tags = tags if start == 0 else []
            for attempt in range(5):  # SQLite may be busy while another run writes
                try:
                    self.client.log_batch(self.run_id, metrics=chunk, tags=chunk_tags)
                    break
                except Exception as exc:
                    if attempt == 4:
                        self._errors.append(f"{type(exc).__name__}: {exc}")
                    else:
                        time.sleep(0.2 * (attempt + 1))
