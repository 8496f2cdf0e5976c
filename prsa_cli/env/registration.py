"""Register ``prsa/MaplessNav-v0`` with gymnasium, without importing gymnasium early.

``import prsa_cli`` calls :func:`register_envs`. Importing gymnasium costs about
0.17 s (numpy included), which would double the start-up of ``prsa --help``. An env
can only be made after gymnasium is imported, so registering at that moment is
equivalent: if gymnasium is already imported we register now, otherwise a one-shot
import hook registers as soon as ``import gymnasium`` finishes. The registration
records an entry-point string only; the env module is imported by ``gymnasium.make``.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Sequence
from types import ModuleType

ENV_ID = "prsa/MaplessNav-v0"
ENTRY_POINT = "prsa_cli.env.nav_env:MaplessNavEnv"


def _register_now() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:  # importing twice must not warn about overriding
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)


class _RegisteringLoader(importlib.abc.Loader):
    """Runs gymnasium's own loader, then registers our env."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self._loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self._loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self._loader.exec_module(module)
        _register_now()


class _RegisterOnImport(importlib.abc.MetaPathFinder):
    """One-shot finder: wraps the loader of the top-level ``gymnasium`` package."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)  # before find_spec below, so it cannot recurse
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec


def register_envs() -> None:
    """Make ``gymnasium.make(ENV_ID)`` work; cheap and idempotent."""
    if "gymnasium" in sys.modules:
        _register_now()
    elif not any(isinstance(finder, _RegisterOnImport) for finder in sys.meta_path):
        sys.meta_path.insert(0, _RegisterOnImport())
