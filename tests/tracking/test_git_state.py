"""The code a run records without git (a Docker image): the commit and tree state baked in by the
build (``PRSA_GIT_COMMIT``, ``PRSA_GIT_DIRTY``), unknown when not given."""

from __future__ import annotations

import subprocess
from typing import Any

import pytest

from prsa_cli.tracking import provenance


@pytest.mark.parametrize(
    ("dirty", "expected"), [("false", False), ("true", True), ("", None), ("maybe", None)]
)
def test_without_git_the_build_args_give_commit_and_tree_state(
    monkeypatch: pytest.MonkeyPatch, dirty: str, expected: bool | None
) -> None:
    def no_git(*args: Any, **kwargs: Any) -> Any:
        raise FileNotFoundError("git")

    monkeypatch.setattr(subprocess, "run", no_git)
    monkeypatch.setenv("PRSA_GIT_COMMIT", "a" * 40)
    monkeypatch.setenv("PRSA_GIT_DIRTY", dirty)
    assert provenance.git_state() == ("a" * 40, expected)


def test_without_git_or_build_args_both_are_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_git(*args: Any, **kwargs: Any) -> Any:
        raise FileNotFoundError("git")

    monkeypatch.setattr(subprocess, "run", no_git)
    monkeypatch.delenv("PRSA_GIT_COMMIT", raising=False)
    monkeypatch.delenv("PRSA_GIT_DIRTY", raising=False)
    assert provenance.git_state() == ("unknown", None)
