"""`prsa sweep` input errors: exit code 2, one readable message, nothing written."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--address", "10.0.0.5:6379"], "--address needs --backend ray"),
        (["--gpus-per-job", "1"], "--gpus-per-job needs --backend ray"),
        (["--cpus-per-job", "64"], "exceeds the"),
        (["--set", "algorithm.threads=2", "--cpus-per-job", "1"], "fewer than the 2 torch threads"),
        (["--backend", "dask"], "dask"),
        (["--retries", "-1"], "greater than or equal to 0"),
        (["--exp", "nope"], "no experiment named 'nope'"),
    ],
)
def test_bad_options_exit_2_and_write_nothing(
    store_dir: Path, spec_file: Path, args: list[str], message: str
) -> None:
    result = CliRunner().invoke(app, ["sweep", str(spec_file), *args])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.output.split())
    assert "Traceback" not in result.output
    assert not store_dir.exists()


def test_ray_backend_without_ray_says_how_to_install_it(
    store_dir: Path, spec_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ModuleNotFoundError
    result = CliRunner().invoke(app, ["sweep", str(spec_file), "--backend", "ray"])
    assert result.exit_code == 2, result.output
    assert "pip install 'prsa[ray]'" in result.output
    assert not store_dir.exists()
