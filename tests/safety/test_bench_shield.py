"""``prsa bench shield`` through the CLI: a short run reports both paths and the reference ratio."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from prsa_cli.cli.app import app


def test_bench_shield_json_reports_the_compiled_and_the_reference_cost() -> None:
    result = CliRunner().invoke(app, ["bench", "shield", "--steps", "60", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["world"] == "denv0" and data["steps"] == 60 and data["target_ms"] == 0.2
    assert data["all_median_us"] > 0.0 and data["reference_median_us"] > 0.0
    assert data["speedup"] == data["reference_median_us"] / data["all_median_us"]
    assert 0.0 <= data["intervened_share"] <= 1.0


def test_bench_shield_rejects_too_few_steps() -> None:
    result = CliRunner().invoke(app, ["bench", "shield", "--steps", "3"])
    assert result.exit_code == 2
