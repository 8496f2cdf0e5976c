"""The layer and size rules of issue 32's house, each first shown to catch a planted violation."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from tests.architecture import rules
from tests.architecture.imports import PACKAGE


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    package = tmp_path / "pkg"
    for rel, text in files.items():
        path = package / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return package


def test_a_planted_mlflow_import_outside_tracking_is_caught(tmp_path: Path) -> None:
    package = _plant(
        tmp_path,
        {
            "tracking/store.py": "import mlflow\n",  # allowed
            "reporting/tables.py": "def f():\n    from mlflow.entities import Run\n    return Run\n",
            "cli/app.py": "import mlflow.tracking as t\n",
            "env/ok.py": "import mlflowish\nfrom prsa_cli import tracking\n",  # not mlflow
        },
    )
    found = rules.mlflow_imports(package)
    assert [f.split(":")[0] for f in found] == ["pkg/cli/app.py", "pkg/reporting/tables.py"]


def test_only_the_tracking_package_imports_mlflow() -> None:
    assert rules.mlflow_imports(PACKAGE) == []


def test_a_planted_run_status_literal_is_caught_but_not_in_prose(tmp_path: Path) -> None:
    package = _plant(
        tmp_path,
        {
            "tracking/tags.py": 'FINISHED = "FINISHED"\n',  # the one home
            "experiments/run.py": '''\
                """A run ends "FINISHED" or KILLED: prose may say so."""
                def done(status):
                    """True when "FINISHED"."""
                    return status == "FINISHED" or status in ("KILLED", "paused")
                ''',
        },
    )
    found = rules.status_literals(package)
    assert found == ["pkg/experiments/run.py:4: 'FINISHED'", "pkg/experiments/run.py:4: 'KILLED'"]


def test_no_run_status_literal_outside_the_tracking_package() -> None:
    assert rules.status_literals(PACKAGE) == []


def test_planted_long_modules_and_functions_are_caught_outside_kernels(tmp_path: Path) -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(rules.MAX_FUNCTION_LINES))  # def line + 60 = 61
    package = _plant(
        tmp_path,
        {
            "a/long.py": "def f():\n" + body,
            "a/short.py": "def g():\n" + body[: -len("    x59 = 59\n")],  # exactly 60
            "a/big.py": "x = 1\n" * (rules.MAX_MODULE_LINES + 1),
            "a/_kernels.py": "def k():\n" + body * 10,  # a numba kernel: exempt from both
        },
    )
    assert rules.long_functions(package) == ["pkg/a/long.py:1: f (61 lines)"]
    assert rules.long_modules(package) == ["pkg/a/big.py:1: 501 lines"]


@pytest.mark.parametrize("rule", [rules.long_modules, rules.long_functions], ids=["modules", "functions"])
def test_no_module_over_500_and_no_function_over_60_lines_outside_the_numba_kernels(rule: object) -> None:
    assert callable(rule)
    assert rule(PACKAGE) == []
