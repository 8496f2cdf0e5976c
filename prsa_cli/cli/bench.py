"""``prsa bench``: hot-path benchmarks that print figures (never timed asserts).

Each benchmark lives in ``prsa_cli/cli/bench_<name>.py`` and exposes
``register(bench_app)``; this module collects them (a missing one is an import error).
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    help="Benchmarks of the hot paths (simulator, env, training, planners).", no_args_is_help=True
)

for _name in ("sim", "env", "train", "learn", "planners", "onnx", "shield"):
    importlib.import_module(f"prsa_cli.cli.bench_{_name}").register(app)
