"""`prsa sweep --backend ray` on a real Ray instance started by the sweep on 127.0.0.1 (2 CPUs here).

One sweep of 2 configurations × 2 seeds (with `--eval`) serves three checks: the MLflow layout
(a parent run per configuration, a child per seed), `prsa table` reading the results back,
and bit-equal metrics against the same job trained by `prsa train`'s function in-process.
"""

from __future__ import annotations

import json
import secrets
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from tests.sweep.conftest import assert_same_metrics, histories, open_store, train_runs, write_spec

pytest.importorskip("ray")


@pytest.fixture(scope="module")
def ray_sweep(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from prsa_cli.cli.app import app

    folder = tmp_path_factory.mktemp("ray")
    spec = write_spec(folder)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PRSA_RUNS_DIR", str(folder / "runs"))
        mp.delenv("MLFLOW_TRACKING_URI", raising=False)
        mp.delenv("RAY_ADDRESS", raising=False)
        # Ray >= 2.50 enables token authentication by default; a token in the environment
        # keeps this throwaway instance from writing one to ~/.ray/auth_token.
        mp.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
        mp.chdir(folder)
        result = CliRunner().invoke(app, ["sweep", str(spec), "--backend", "ray", "--eval"])
        assert result.exit_code == 0, result.output
        table = CliRunner().invoke(app, ["table", "tiny", "--spec", str(spec), "--json"])
        store = open_store()
        runs = train_runs(store, "tiny")
        parents = {
            r.info.run_id: r
            for r in store.client.search_runs(
                [store.experiment("tiny").experiment_id], "tags.`prsa.run_type` = 'config'"
            )
        }
        return {
            "output": result.output,
            "table": table,
            "store": store,
            "runs": runs,
            "parents": parents,
            "spec": spec,
        }


def test_one_parent_per_configuration_one_child_per_seed(ray_sweep: Any) -> None:
    runs, parents = ray_sweep["runs"], ray_sweep["parents"]
    assert "Ray (a local Ray instance on 127.0.0.1" in ray_sweep["output"]
    assert sorted(p.data.tags["prsa.configuration"] for p in parents.values()) == ["r1", "r2"]
    assert len(runs) == 4
    children: dict[str, list[str]] = {}
    for run in runs:
        assert run.info.status == "FINISHED"
        assert run.data.tags["prsa.step"] == "300"
        parent = parents[run.data.tags["mlflow.parentRunId"]]
        assert parent.data.tags["prsa.configuration"] == run.data.tags["prsa.configuration"]
        children.setdefault(parent.data.tags["prsa.configuration"], []).append(run.data.tags["prsa.seed"])
    assert {k: sorted(v) for k, v in children.items()} == {"r1": ["0", "1"], "r2": ["0", "1"]}
    # the parents existed before any worker started: every child starts after its parent
    for run in runs:
        assert parents[run.data.tags["mlflow.parentRunId"]].info.start_time <= run.info.start_time


def test_prsa_table_reads_back_the_sweep(ray_sweep: Any) -> None:
    table = ray_sweep["table"]
    assert table.exit_code == 0, table.output
    doc = json.loads(table.output[table.output.index("{") :])
    text = json.dumps(doc)
    assert "SAC-R1" in text and "SAC-R2" in text
    # every training run was evaluated by its worker, and the table used those evaluations
    store = ray_sweep["store"]
    evals = store.client.search_runs(
        [store.experiment("tiny").experiment_id], "tags.`prsa.run_type` = 'eval'"
    )
    sources = sorted(e.data.tags["prsa.source_run"] for e in evals)
    assert sources == sorted(r.info.run_id for r in ray_sweep["runs"])
    for run in evals:
        assert run.info.status == "FINISHED"


def test_ray_job_metrics_equal_in_process_training(ray_sweep: Any, reference: Any) -> None:
    (run,) = [
        r
        for r in ray_sweep["runs"]
        if (r.data.tags["prsa.configuration"], r.data.tags["prsa.seed"]) == ("r1", "0")
    ]
    assert_same_metrics(histories(ray_sweep["store"], run.info.run_id), reference)


def test_second_sweep_runs_nothing_again(ray_sweep: Any, tmp_path: Path) -> None:
    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.experiments.sweep import SweepOptions, plan_jobs

    spec = load_experiment(ray_sweep["spec"], "tiny")
    folder = Path(ray_sweep["spec"]).parent
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PRSA_RUNS_DIR", str(folder / "runs"))
        mp.delenv("MLFLOW_TRACKING_URI", raising=False)
        states = plan_jobs(open_store(), spec, SweepOptions(backend="ray", evaluate=True))
    assert [s.status for s in states] == ["skipped"] * 4
