"""``prsa bench env``, ``prsa figure 2``, and the lazy gymnasium registration."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from prsa_cli.env import risk_figure
from prsa_cli.env.observations import beam_angles, prsa_weights
from prsa_cli.simulator.lidar import LidarConfig
from prsa_cli.simulator.lidar import beam_angles as simulator_beam_angles


def run_python(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_importing_prsa_cli_does_not_import_gymnasium_but_registers_the_env():
    out = run_python(
        "import sys, prsa_cli\n"
        "print('gymnasium' in sys.modules)\n"
        "import gymnasium\n"
        "print(gymnasium.spec('prsa/MaplessNav-v0').entry_point)\n"
    )
    assert out.split() == ["False", "prsa_cli.env.nav_env:MaplessNavEnv"]


def test_registration_when_gymnasium_came_first_and_twice_without_warnings():
    out = run_python(
        "import warnings\n"
        "warnings.simplefilter('error')\n"
        "import gymnasium, prsa_cli\n"
        "from prsa_cli.env.registration import register_envs\n"
        "register_envs(); register_envs()\n"
        "print(gymnasium.spec('prsa/MaplessNav-v0').id)\n"
    )
    assert out.strip() == "prsa/MaplessNav-v0"


def test_the_beam_layout_matches_the_simulators():
    lidar = LidarConfig()
    np.testing.assert_allclose(
        beam_angles(lidar.n_beams, lidar.fov), simulator_beam_angles(lidar), atol=1e-15
    )
    # θ_i = angle + fov/2, measured from the right edge: α_i = sin(π·θ_i/fov)
    theta = simulator_beam_angles(lidar) + lidar.fov / 2
    np.testing.assert_allclose(prsa_weights(190, 190.0), np.sin(np.pi * theta / lidar.fov), atol=1e-15)


def test_bench_env_prints_json_with_step_rates():
    result = CliRunner().invoke(app, ["bench", "env", "--steps", "200", "--repeats", "1", "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    cases = {(r["world"], r["observation"], r["reward"]): r for r in data["results"]}
    assert set(cases) == {("senv2", "prsa", "r1"), ("denv0", "prsa", "r1"), ("senv2", "raw", "r3")}
    assert all(r["step_per_s"] > 0 and r["cpu_step_per_s"] > 0 and r["steps"] == 200 for r in cases.values())


def test_bench_env_prints_a_table():
    result = CliRunner().invoke(app, ["bench", "env", "--steps", "100", "--repeats", "1"])
    assert result.exit_code == 0, result.output
    assert "senv2/prsa/r1" in result.output and "step/s" in result.output


def test_figure_2_is_drawn(tmp_path):
    out = tmp_path / "fig2.png"
    result = CliRunner().invoke(app, ["figure", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_figure_2_refuses_a_non_png_name(tmp_path):
    result = CliRunner().invoke(app, ["figure", "2", "--out", str(tmp_path / "fig.jpg")])
    assert result.exit_code == 2 and ".png" in result.output


def test_figure_2_values_are_the_observations_own():
    strategies = risk_figure._strategies()
    ranges = np.full(8, 2.0)
    prsa = risk_figure.threat("PRSA", strategies["PRSA"], ranges)
    # 8 beams over 190°: β·θ_i = 180·(i + ½)/8 degrees; scaled by the peak e^{-0.35}
    expected = [
        math.sin(math.radians(180 * (i + 0.5) / 8)) * math.exp(-2.0) / math.exp(-0.35) for i in range(8)
    ]
    np.testing.assert_allclose(prsa, expected, rtol=1e-6)
    ln = risk_figure.threat("LN", strategies["LN"], ranges)
    np.testing.assert_allclose(ln, (1 - 2.0 / 8) / (1 - 0.35 / 8), rtol=1e-6)
    rec = risk_figure.threat("Rec", strategies["Rec"], ranges)
    np.testing.assert_allclose(rec, 0.35 / 2.0, rtol=1e-6)


def test_figure_2_scenario_rays_hit_what_they_should():
    # the wall at y = −0.9 is hit by the rightmost beam (−83.1°) at 0.9 / sin(83.1°)
    ranges = risk_figure.cast(beam_angles(8, math.radians(190.0)))
    assert ranges[0] == pytest.approx(0.9 / math.sin(math.radians(95 - 11.875)), rel=1e-9)
