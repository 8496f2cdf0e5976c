"""SIGINT and SIGTERM routed to a handler for a block, and the previous handlers put back after it.

Training (a stop flag: the trainer checkpoints and returns) and ``prsa sweep`` (first signal:
stop; second: kill the workers) both stop this way instead of dying mid-write. Off the main
thread, where Python cannot install signal handlers, the block runs without them.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def on_stop_signals(handler: Callable[[int, object], None]) -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM call ``handler(signum, frame)``."""
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
