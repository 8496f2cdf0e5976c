"""End to end through typer's CliRunner: train → eval → table (→ figures), on a tiny spec.

The table's numbers are checked against an independent recomputation from the
per-episode records logged in MLflow.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord

RATES = {"SR": m.success_rate, "CR": m.collision_rate, "LR": m.lost_rate}
OTHERS = {"MNR": m.mean_navigation_risk, "MNS": m.mean_navigation_score}


def _client(runs: Path):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=f"sqlite:///{runs / 'mlflow.db'}")


def _invoke(*args: str) -> str:
    result = CliRunner().invoke(app, list(args))
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output
    return result.output


def _records(client, run, rel: str) -> list[EpisodeRecord]:
    local = Path(client.download_artifacts(run.info.run_id, rel))
    return m.read_records_json(local)


def test_train_eval_table(seeded_store: Path, tiny_spec: Path, tmp_path: Path) -> None:
    runs_dir = seeded_store
    out = _invoke("train", str(tiny_spec), "--exp", "tiny")
    assert "evaluation-only run" in out

    rows = json.loads(_invoke("runs", "--json"))
    assert len(rows) == 4 and {r["status"] for r in rows} == {"FINISHED"}
    client = _client(seeded_store)
    for r in rows:  # wall time of each finished run, from the store's own start and end times
        info = client.get_run(r["run_id"]).info
        assert r["duration_s"] == (info.end_time - info.start_time) / 1000.0 and r["duration_s"] > 0
    assert {(r["configuration"], r["seed"], r["mode"]) for r in rows} == {
        ("irsac", "0", "trained"),
        ("irsac", "1", "trained"),
        ("apf", "0", "evaluation-only"),
        ("apf", "1", "evaluation-only"),
    }
    everything = json.loads(_invoke("runs", "--json", "--all"))
    parents = [r for r in everything if r["run_type"] == "config"]
    assert len(parents) == 2
    assert all(r["parent"] in {p["run_id"] for p in parents} for r in rows)

    # what a training run logged
    client = _client(runs_dir)
    irsac = next(r for r in rows if r["configuration"] == "irsac" and r["seed"] == "0")
    run = client.get_run(irsac["run_id"])
    assert run.data.params["seed"] == "0" and run.data.params["spec_hash"] == run.data.tags["prsa.spec_hash"]
    assert "git_commit" in run.data.params and "version.torch" in run.data.params
    assert run.data.params["configuration.algorithm.batch_size"] == "32"
    assert run.data.tags["prsa.threads"] == "1"
    artifacts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"spec.toml", "spec.json", "model"} <= artifacts
    models = {a.path for a in client.list_artifacts(run.info.run_id, "model")}
    assert "model/final.pt" in models and any(p.startswith("model/step_") for p in models)
    assert len(client.get_metric_history(run.info.run_id, "eval/train/SR")) == 2  # at 150 and 300 steps
    assert client.get_metric_history(run.info.run_id, "charts/episodic_return")
    assert any(k.startswith("losses/") for k in run.data.metrics)
    local = runs_dir / "local" / run.info.run_id / "checkpoints"
    assert sorted(p.name for p in local.iterdir())[-1] == "ckpt_000000000300.pt"

    # training again skips what is done
    again = _invoke("train", str(tiny_spec), "--exp", "tiny")
    assert again.count("already trained") == 4
    assert len(json.loads(_invoke("runs", "--json"))) == 4

    out = _invoke("eval", "--exp", "tiny")
    assert "SR" in out and "senv0" in out

    table_dir = tmp_path / "tables"
    table = json.loads(_invoke("table", "tiny", "--spec", str(tiny_spec), "--out", str(table_dir), "--json"))
    assert {Path(f).name for f in table["files"]} == {"tiny.md", "tiny.csv", "tiny.tex"}

    # independent recomputation from the logged records
    exp = client.get_experiment_by_name("tiny")
    evals = client.search_runs([exp.experiment_id], "tags.`prsa.run_type` = 'eval'")
    assert len(evals) == 4
    values: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for ev in evals:
        label = ev.data.tags["prsa.label"]
        for env in json.loads(ev.data.tags["prsa.envs"]):
            records = _records(client, ev, f"records/{env}.json")
            assert len(records) == 3
            for name, fn in {**RATES, **OTHERS}.items():
                scale = 100.0 if name in RATES else 1.0
                values[label, env, name].append(scale * fn(records))
    cells = {(r["configuration"], r["env"]): r["cells"] for r in table["rows"]}
    assert set(cells) == {("IRSAC", "train"), ("IRSAC", "senv0"), ("APF", "train"), ("APF", "senv0")}
    for (label, env, name), per_seed in values.items():
        cell = cells[label, env][name]
        assert cell["mean"] == pytest.approx(float(np.mean(per_seed)), abs=1e-12)
        if len(cell["per_seed"]) == 1:  # seeds whose records are identical copies are shown once
            assert len(set(per_seed)) == 1
            per_seed = per_seed[:1]
        assert sorted(cell["per_seed"]) == pytest.approx(sorted(per_seed))
        low, high = cell["ci"]
        assert low - 1e-12 <= cell["mean"] <= high + 1e-12
        assert math.isnan(cell["iqm"])  # an IQM only from 5 seeds on
    with (table_dir / "tiny.csv").open() as fh:
        for row in csv.DictReader(fh):
            mean = float(row["mean"])
            expected = float(np.mean(values[row["configuration"], row["env"], row["metric"]]))
            assert mean == pytest.approx(expected, abs=1e-12) or (math.isnan(mean) and math.isnan(expected))
    assert (
        "IRSAC" in (table_dir / "tiny.md").read_text() and "\\toprule" in (table_dir / "tiny.tex").read_text()
    )

    # the evaluation runs logged their tables and trajectory figures
    ev = evals[0]
    paths = {a.path for a in client.list_artifacts(ev.info.run_id)}
    assert {"records", "trajectories", "figures", "summary.csv", "summary.md"} <= paths
    assert "train/SR" in ev.data.metrics and "all/SR" in ev.data.metrics

    # figures from the same runs
    from prsa_cli.reporting import figures, trajectory_figures

    for draw in (
        figures.draw_figure7,
        trajectory_figures.draw_figure8,
        figures.draw_figure9,
        figures.draw_figure10,
        figures.draw_figure11,
    ):
        png = draw(tmp_path / f"{draw.__name__}.png", which="tiny")
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.with_suffix(".csv").is_file()  # the table behind the figure

    # the tables behind the figures hold what was plotted: the bars are the table's cells,
    # the trajectory panels count the records' outcomes
    with (tmp_path / "draw_figure10.csv").open() as fh:
        bars = list(csv.DictReader(fh))
    assert bars and all(
        float(b["mean"])
        == pytest.approx(float(np.mean(values[b["configuration"], b["env"], b["metric"]])), abs=1e-9)
        for b in bars
        if b["metric"] in RATES or b["metric"] in OTHERS
    )
    with (tmp_path / "draw_figure8.csv").open() as fh:
        panels = list(csv.DictReader(fh))
    drawn: dict[tuple[str, str], list[float]] = defaultdict(list)
    for panel in panels:
        drawn[panel["configuration"], panel["env"]].append(
            100.0 * int(panel["success"]) / int(panel["episodes"])
        )
    assert drawn and all(
        sorted(sr) == pytest.approx(sorted(values[(*key, "SR")])) for key, sr in drawn.items()
    )
    with (tmp_path / "draw_figure9.csv").open() as fh:
        curve = list(csv.DictReader(fh))
    irsac = [r for r in curve if r["configuration"] == "IRSAC" and r["env"] == "train"]
    assert [float(r["env_step"]) for r in irsac] == sorted(float(r["env_step"]) for r in irsac) and irsac


def _write_ros_map(folder: Path) -> Path:
    """A 6 m × 6 m room as a ROS map_server map: 60 × 60 cells of 0.1 m, walls on the border."""
    size = 60
    pixels = np.full((size, size), 254, dtype=np.uint8)
    pixels[:2, :] = pixels[-2:, :] = pixels[:, :2] = pixels[:, -2:] = 0
    pixels[25:35, 28:32] = 0  # a pillar
    (folder / "room.pgm").write_bytes(f"P5\n{size} {size}\n255\n".encode() + pixels.tobytes())
    yaml = folder / "room.yaml"
    yaml.write_text(
        "image: room.pgm\nresolution: 0.1\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    return yaml


@pytest.mark.slow
def test_eval_on_a_map_and_on_named_envs(seeded_store: Path, tiny_spec: Path, tmp_path: Path) -> None:
    _invoke("train", str(tiny_spec), "--exp", "tiny", "--seed", "0", "--config", "apf")
    (row,) = json.loads(_invoke("runs", "--json"))
    out = _invoke("eval", "--run", row["run_id"], "--map", str(_write_ros_map(tmp_path)), "--episodes", "2")
    assert "room" in out
    out = _invoke("eval", "--run", row["run_id"][:10], "--envs", "train,denv0@0.2", "--episodes", "2")
    assert "denv0@0.2" in out
    client = _client(seeded_store)
    evals = client.search_runs(
        [client.get_experiment_by_name("tiny").experiment_id], "tags.`prsa.run_type` = 'eval'"
    )
    assert sorted(json.loads(e.data.tags["prsa.envs"])[0] for e in evals) == ["room", "train"]


@pytest.mark.parametrize(
    ("args", "code", "expect"),
    [
        (["eval", "--run", "0123456789abcdef"], 1, "no run with id"),
        (["eval"], 2, "give --run ID"),
        (["eval", "--exp", "tiny", "--envs", "mars"], 2, "unknown world 'mars'"),
        (["eval", "--exp", "tiny", "--map", "/nonexistent/map.yaml"], 2, "file not found"),
        (["resume", "--run", "0123456789abcdef"], 1, "no run with id"),
        (["table", "nothing"], 1, "no MLflow experiment 'nothing'"),
    ],
)
def test_bad_eval_table_resume_requests(
    args: list[str], code: int, expect: str, seeded_store: Path, tiny_spec: Path
) -> None:
    _invoke("train", str(tiny_spec), "--exp", "tiny", "--seed", "0", "--config", "apf")
    result = CliRunner().invoke(app, args)
    assert result.exit_code == code, result.output
    assert expect in result.output and "Traceback" not in result.output


def test_commands_on_an_empty_project(store_dir: Path) -> None:
    for args in (["runs"], ["table", "3"], ["eval", "--exp", "table3"], ["resume", "--run", "abc123"]):
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 1, result.output
        assert "no runs yet" in result.output
    assert not store_dir.exists()


def test_schema_and_validate() -> None:
    schema = json.loads(_invoke("schema"))
    assert schema["title"].startswith("prsa experiment")
    out = _invoke("validate", str(Path(__file__).resolve().parents[2] / "experiments.toml"))
    for name in ("table3", "table4", "fig7", "fig8", "fig9", "fig10", "fig11", "quickstart"):
        assert f"experiment {name}:" in out
