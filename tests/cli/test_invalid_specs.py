"""The corpus of invalid specs: each exits with code 2, names the problem, shows no
traceback, creates no run and writes nothing under ``runs/``.

Each file in ``tests/experiments/invalid_specs/`` starts with ``# expect: TEXT``, a
fragment the report must contain (usually the key path in the file and the message).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from tests.cli.conftest import REPO, TINY_SPEC

CORPUS = REPO / "tests" / "experiments" / "invalid_specs"
CASES = sorted(CORPUS.glob("*.toml"))


def _snapshot(folder: Path) -> dict[str, float]:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.stat().st_mtime for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def project_runs() -> dict[str, float]:
    return _snapshot(REPO / "runs")


def _expect(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} lacks its '# expect:' line"
    return first.removeprefix("# expect: ")


def _check_rejected(result: object, store_dir: Path, expect: str) -> None:
    output = result.output  # type: ignore[attr-defined]
    assert result.exit_code == 2, output  # type: ignore[attr-defined]
    assert "Traceback" not in output
    assert "error:" in output
    assert expect in output, output
    assert not store_dir.exists(), "an invalid spec must not create the store"


def test_corpus_is_large_enough() -> None:
    assert len(CASES) >= 30


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_invalid_spec_is_rejected(path: Path, store_dir: Path, project_runs: dict[str, float]) -> None:
    result = CliRunner().invoke(app, ["train", str(path), "--exp", "x"])
    _check_rejected(result, store_dir, _expect(path))
    assert _snapshot(REPO / "runs") == project_runs, (
        "the project's runs/ was touched (note: a training running in this checkout writes there too; "
        "run the suite when none is)"
    )


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--exp", "nope"], "no experiment named 'nope'"),
        (["--exp", "tiny", "--config", "nope"], "no configuration named nope"),
        (["--exp", "tiny", "--set", "training.total_steps"], "expected KEY.PATH=VALUE"),
        (["--exp", "tiny", "--set", "training..x=1"], "is not a dotted key path"),
        (
            ["--exp", "tiny", "--set", "training.total_steps=-1"],
            "--set training.total_steps=-1: Input should be",
        ),
        (["--exp", "tiny", "--set", "training.totl_steps=5"], "--set training.totl_steps=5: unknown key"),
        (["--exp", "tiny", "--set", "reward.kind=r9"], "unknown reward 'r9'"),
        (["--exp", "tiny", "--set", "env.goal_radius=nan"], "must be a finite number"),
        (["--exp", "tiny", "--seed", "-3"], "--seed"),
        (["--exp", "tiny", "--set", "name=other"], "cannot be overridden"),
    ],
)
def test_invalid_command_line(args: list[str], expect: str, store_dir: Path, tmp_path: Path) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY_SPEC)
    result = CliRunner().invoke(app, ["train", str(spec), *args])
    _check_rejected(result, store_dir, expect)


def test_missing_spec_file(store_dir: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["train", str(tmp_path / "absent.toml")])
    _check_rejected(result, store_dir, "file not found")


def test_spec_is_a_folder(store_dir: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["train", str(tmp_path)])
    _check_rejected(result, store_dir, "not a file")


def test_spec_not_utf8(store_dir: Path, tmp_path: Path) -> None:
    spec = tmp_path / "latin1.toml"
    spec.write_bytes(b"version = 1\n# \xe9\xff\n")
    result = CliRunner().invoke(app, ["train", str(spec)])
    _check_rejected(result, store_dir, "cannot be read")


def test_several_experiments_need_exp(store_dir: Path) -> None:
    result = CliRunner().invoke(app, ["train", str(REPO / "experiments.toml")])
    _check_rejected(result, store_dir, "choose one with --exp")


def test_malformed_world_file(store_dir: Path, tmp_path: Path) -> None:
    world = tmp_path / "broken_world.toml"
    world.write_text('name = "broken"\nbounds = [0, 0, -5, 5]\n')
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY_SPEC.replace('env = { world = "train"', 'env = { world = "broken_world.toml"'))
    result = CliRunner().invoke(app, ["train", str(spec), "--exp", "tiny"])
    _check_rejected(result, store_dir, "experiments.tiny.env.world")


def test_dry_run_writes_nothing(store_dir: Path, tiny_spec: Path) -> None:
    result = CliRunner().invoke(app, ["train", str(tiny_spec), "--exp", "tiny", "--dry-run"])
    assert result.exit_code == 0, result.output
    assert "IRSAC" in result.output and "eval only" in result.output
    assert not store_dir.exists()
