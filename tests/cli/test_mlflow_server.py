"""The pipeline against a real ``mlflow server`` on 127.0.0.1 (a random free port).

The server proxies artifacts (``mlflow-artifacts:/``), so this also exercises the
download path of ``prsa eval`` and ``prsa table``. The local training state
(checkpoints with the replay buffer) still goes to ``PRSA_RUNS_DIR``. The server
itself is the ``mlflow_server`` fixture of ``conftest.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app

pytestmark = pytest.mark.slow  # a real server / cluster: the full run only


def test_pipeline_on_a_tracking_server(
    mlflow_server: str, store_dir: Path, tiny_spec: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    runner = CliRunner()
    for args in (
        ["train", str(tiny_spec), "--exp", "tiny", "--seed", "0"],
        ["eval", "--exp", "tiny"],
        ["table", "tiny", "--spec", str(tiny_spec), "--out", str(tmp_path / "out")],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == 0, result.output
    rows = json.loads(runner.invoke(app, ["runs", "--json"]).output)
    assert {(r["configuration"], r["status"]) for r in rows} == {("irsac", "FINISHED"), ("apf", "FINISHED")}

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=mlflow_server)
    run = client.get_run(next(r["run_id"] for r in rows if r["configuration"] == "irsac"))
    assert run.info.artifact_uri.startswith("mlflow-artifacts:")
    assert "model/final.pt" in {a.path for a in client.list_artifacts(run.info.run_id, "model")}
    assert (tmp_path / "out" / "tiny.md").read_text().count("IRSAC") == 2  # train and senv0 rows
    assert not (store_dir / "mlflow.db").exists()  # nothing went to the embedded store
    assert (store_dir / "local" / run.info.run_id / "checkpoints").is_dir()
