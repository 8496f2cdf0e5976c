"""``prsa bench``: hot-path benchmarks that print figures (never timed asserts).

Each benchmark lives in ``prsa_cli/cli/bench_<name>.py`` and exposes
``register(bench_app)``; this module only collects the ones that exist.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    help="Benchmarks of the hot paths (simulator, env, training, planners).", no_args_is_help=True
)

for _name in ("sim", "env", "train", "learn", "planners"):
    try:
        _module = importlib.import_module(f"prsa_cli.cli.bench_{_name}")
    except ModuleNotFoundError as _exc:
        if _exc.name != f"prsa_cli.cli.bench_{_name}":
            raise
        continue
    _module.register(app)
