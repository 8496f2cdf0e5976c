"""``prsa bench planners`` through the CLI: the JSON has every timed part, and a bad option exits 2."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from prsa_cli.cli.app import app


def test_bench_planners_json_reports_each_part():
    result = CliRunner().invoke(
        app, ["bench", "planners", "--world", "senv0", "--episodes", "1", "--max-steps", "40", "--json"]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["benchmark"] == "planners" and data["dwa_samples"] == "20 x 40"
    for part in ("apf_decision", "movebase_decision", "movebase_dwa", "movebase_local_step"):
        assert data[part]["count"] == 40, part
        assert 0.0 < data[part]["median_ms"] <= data[part]["p99_ms"]
    # planner_frequency 0 (move_base's default): one plan per goal, more only after a failed control step
    assert data["movebase_global_replan"]["count"] >= 1
    assert sum(data["apf_outcomes"].values()) == 1


def test_bench_planners_rejects_a_bad_option():
    result = CliRunner().invoke(app, ["bench", "planners", "--episodes", "0"])
    assert result.exit_code == 2
