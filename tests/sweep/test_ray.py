"""`prsa sweep --backend ray` on a real Ray instance started by the sweep on 127.0.0.1 (2 CPUs here).

One sweep of 2 configurations × 2 seeds (with `--eval`), during which the worker of one job is
killed, serves every check: the MLflow layout (a parent run per configuration, a child per
seed), `prsa table` reading the results back, the retry of the killed job from its checkpoint,
and bit-equal metrics against the same job trained by `prsa train`'s function in-process.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import ray  # noqa: F401  (the ray extra; CI installs it, so a missing Ray fails loudly)
from typer.testing import CliRunner

from tests.sweep.conftest import assert_same_metrics, histories, open_store, train_runs, write_spec

pytestmark = pytest.mark.slow  # a real server / cluster: the full run only


def _kill_worker_after_checkpoint(runs: Path, configuration: str, seed: str, deadline: float) -> str:
    """SIGKILL the Ray worker that trains (configuration, seed) once its run has a checkpoint."""
    while time.monotonic() < deadline:
        for folder in (runs / "local").glob("*"):
            if not list(folder.glob("checkpoints/ckpt_*.pt")):
                continue
            found = open_store().client.get_run(folder.name).data.tags
            if (found.get("prsa.configuration"), found.get("prsa.seed")) == (configuration, seed):
                os.kill(int(found["prsa.pid"]), signal.SIGKILL)
                return folder.name
        time.sleep(0.1)
    pytest.fail(f"job ({configuration}, {seed}) wrote no checkpoint in time")


@pytest.fixture(scope="module")
def ray_sweep(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The sweep, with the worker of job (r2, seed 1) killed after its first checkpoint."""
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
        out: dict[str, Any] = {}
        args = ["sweep", str(spec), "--backend", "ray", "--eval", "--retries", "1"]
        sweep = threading.Thread(target=lambda: out.update(result=CliRunner().invoke(app, args)))
        sweep.start()
        try:
            # generous deadline: on a loaded 2-core box the last job starts late
            deadline = time.monotonic() + 900
            killed = _kill_worker_after_checkpoint(folder / "runs", "r2", "1", deadline)
        finally:
            sweep.join(900)
        result = out["result"]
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
            "killed": killed,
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


def test_killed_ray_worker_is_retried_from_its_checkpoint(ray_sweep: Any) -> None:
    run = ray_sweep["store"].client.get_run(ray_sweep["killed"])
    assert run.info.status == "FINISHED"
    assert run.data.tags["prsa.resumes"] == "1"  # the retry continued this run
    assert run.data.tags["prsa.sweep.attempts"] == "2"
    assert "WorkerCrashedError" in run.data.tags["prsa.sweep.worker_died"]
    assert (
        sum(r.data.tags["prsa.spec_hash"] == run.data.tags["prsa.spec_hash"] for r in ray_sweep["runs"]) == 1
    )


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
