"""The static checks the style guide asks for, run with the tests so that CI keeps them: ruff's
lint and format checks over the repository, and mypy (strict, with pyproject.toml's settings)
over the package, the tests and the benchmarks. Both tools are pinned in the ``dev`` extra."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=REPO, capture_output=True, text=True, timeout=540, check=False
    )


def test_ruff_lint_and_format_find_nothing() -> None:
    for args in (("ruff", "check", "."), ("ruff", "format", "--check", ".")):
        result = _run(*args)
        assert result.returncode == 0, f"{' '.join(args)}:\n{result.stdout}{result.stderr}"


@pytest.mark.slow
def test_mypy_finds_nothing_in_the_package_tests_and_benchmarks() -> None:
    result = _run("mypy", "prsa_cli", "tests", "benchmarks")
    assert result.returncode == 0, f"mypy prsa_cli tests benchmarks:\n{result.stdout}{result.stderr}"
