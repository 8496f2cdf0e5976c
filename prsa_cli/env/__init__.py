"""The navigation task as a gymnasium environment: observations, rewards, metrics.

Nothing is imported eagerly (``import prsa_cli`` imports ``prsa_cli.env.registration``
on every start of the CLI); the names below load their module on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ENV_ID": "prsa_cli.env.registration",
    "MaplessNavEnv": "prsa_cli.env.nav_env",
    "make_observation": "prsa_cli.env.observations",
    "make_reward": "prsa_cli.env.rewards",
    "EpisodeRecord": "prsa_cli.env.metrics",
    "summarize": "prsa_cli.env.metrics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
