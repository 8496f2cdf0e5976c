"""What a user sees in the MLflow UI: configuration runs that span their seeds, the
experiment kind tag, and a printed runs-page URL that opens MLflow's runs table (its
``workflowType=machine_learning`` view) rather than the GenAI view."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app


@pytest.mark.slow
def test_parents_span_their_children_and_the_url_opens_the_runs_table(
    seeded_store: Path, tiny_spec: Path
) -> None:
    runner = CliRunner()
    trained = runner.invoke(app, ["train", str(tiny_spec), "--exp", "tiny", "--seed", "0"])
    assert trained.exit_code == 0, trained.output
    evaluated = runner.invoke(app, ["eval", "--exp", "tiny"])
    assert evaluated.exit_code == 0, evaluated.output

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{seeded_store / 'mlflow.db'}")
    exp = client.get_experiment_by_name("tiny")
    assert exp is not None and exp.tags["mlflow.experimentKind"] == "custom_model_development"
    for output in (trained.output, evaluated.output):
        urls = re.findall(
            r"http://127\.0\.0\.1:5000/#/experiments/(\d+)\?workflowType=machine_learning", output
        )
        assert urls == [exp.experiment_id], output

    runs = client.search_runs([exp.experiment_id], max_results=100)
    by_parent: dict[str, list] = {}  # type: ignore[type-arg]
    for run in runs:
        by_parent.setdefault(run.data.tags.get("mlflow.parentRunId", ""), []).append(run)
    configs = [r for r in runs if r.data.tags.get("prsa.run_type") == "config"]
    assert len(configs) == 2
    for config in configs:
        below = list(by_parent[config.info.run_id])
        below += [e for seed_run in list(below) for e in by_parent.get(seed_run.info.run_id, [])]
        assert {r.data.tags["prsa.run_type"] for r in below} == {"train", "eval"}
        assert config.info.start_time <= min(r.info.start_time for r in below)
        assert config.info.end_time == max(r.info.end_time for r in below)
