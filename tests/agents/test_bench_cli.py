"""``prsa bench train`` through the CLI (tiny sizes: a smoke of the wiring and the JSON)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app


@pytest.mark.slow
def test_bench_train_json_has_steps_per_s_and_ratio() -> None:
    args = ["bench", "train", "--hidden", "16", "--steps", "10", "--rounds", "2", "--threads", "1", "--json"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    rows = {r["agent"]: r for r in doc["results"]}
    assert set(rows) >= {"sac", "irsac", "td3"}
    peak = doc["matmul_peak_gflop_s"]["16"]
    for row in rows.values():
        assert row["steps_per_s"] > 0 and len(row["rounds"]) == 2 and row["hidden"] == 16
        # the roofline columns follow from the counted work and the measured peak
        assert row["gflop_per_update"] > 0
        assert row["floor_steps_per_s"] == pytest.approx(peak / row["gflop_per_update"], rel=1e-2)
        assert row["attained_gflop_s"] == pytest.approx(
            row["gflop_per_update"] * row["steps_per_s"], rel=1e-2
        )
    # IRSAC does SAC's work plus the ICM's (512-256-64 features on s and s')
    assert rows["irsac"]["gflop_per_update"] > rows["sac"]["gflop_per_update"]
    if "sb3_sac" in rows:
        assert rows["sb3_sac"]["ratio_vs_sb3"] == 1.0
        assert rows["sac"]["ratio_vs_sb3"] == pytest.approx(
            rows["sac"]["steps_per_s"] / rows["sb3_sac"]["steps_per_s"], rel=1e-2
        )
        assert rows["sac"]["max_ratio_vs_sb3"] == pytest.approx(
            rows["sac"]["floor_steps_per_s"] / rows["sb3_sac"]["steps_per_s"], rel=1e-2
        )


def test_bench_train_table_and_bad_input() -> None:
    ok = CliRunner().invoke(
        app,
        [
            "bench",
            "train",
            "--hidden",
            "8",
            "--steps",
            "10",
            "--rounds",
            "1",
            "--agents",
            "sac",
            "--threads",
            "1",
        ],
    )
    assert ok.exit_code == 0, ok.output
    assert "steps/s" in ok.stdout and "sac" in ok.stdout
    bad = CliRunner().invoke(app, ["bench", "train", "--hidden", "abc"])
    assert bad.exit_code == 2 and "--hidden" in bad.output
    bad = CliRunner().invoke(app, ["bench", "train", "--agents", "ppo"])
    assert bad.exit_code == 2 and "ppo" in bad.output


@pytest.mark.parametrize("kind", ["sac", "irsac", "td3"])
def test_bench_does_one_update_per_env_step_like_sb3(kind: str) -> None:
    # the training default updates every 2nd step; the bench must not inherit that, or its
    # steps/s would count half the work of SB3's train_freq = 1
    from prsa_cli.agents.trainer import Trainer
    from prsa_cli.bench.train import bench_agent_config, make_bench_env

    cfg = bench_agent_config(kind, hidden=8, threads=1, warmup=20)
    trainer = Trainer(make_bench_env()[0], cfg, seed=0, total_steps=10**6)
    trainer.run(until=40)
    before = trainer.n_updates
    trainer.run(until=50)
    assert trainer.n_updates - before == 10


def test_bench_train_names_the_env_each_agent_is_timed_on() -> None:
    from prsa_cli.bench.train import env_label

    nav = "prsa/MaplessNav-v0 (world train, prsa, r1)"
    itd3 = "itd3: prsa/MaplessNav-v0 (world train, raw, r3)"  # the reference network's raw scan
    assert env_label(["sac", "sb3_sac"]) == nav
    assert env_label(["itd3"]) == itd3
    assert env_label(["itd3", "sac"]) == f"{nav}; {itd3}"
