"""Planner configs: ranges, extra keys, the InputError path, make_planner, light import."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pydantic import ValidationError

from prsa_cli.errors import InputError
from prsa_cli.planners import make_planner
from prsa_cli.planners.config import APFConfig, MoveBaseConfig, parse_planner_config


@pytest.mark.parametrize(
    "data, field",
    [
        ({"kind": "apf", "k_att": -1.0}, "k_att"),
        ({"kind": "apf", "k_rep": -0.1}, "k_rep"),
        ({"kind": "apf", "rho0": 0.0}, "rho0"),
        ({"kind": "apf", "gain": 1.0}, "gain"),
        ({"kind": "movebase", "dwa": {"sim_time": 0.0}}, "dwa.sim_time"),
        ({"kind": "movebase", "dwa": {"sim_time": -1.0}}, "dwa.sim_time"),
        ({"kind": "movebase", "dwa": {"vx_samples": 0}}, "dwa.vx_samples"),
        ({"kind": "movebase", "dwa": {"vth_samples": 0}}, "dwa.vth_samples"),
        ({"kind": "movebase", "dwa": {"path_distance_bias": -32.0}}, "dwa.path_distance_bias"),
        ({"kind": "movebase", "dwa": {"occdist_scale": -0.01}}, "dwa.occdist_scale"),
        ({"kind": "movebase", "costmap": {"resolution": 0.0}}, "costmap.resolution"),
        ({"kind": "movebase", "costmap": {"cost_scaling_factor": -3.0}}, "costmap.cost_scaling_factor"),
        ({"kind": "movebase", "global_planner": {"algorithm": "rrt"}}, "global_planner.algorithm"),
        ({"kind": "movebase", "recovery": {"behaviors": ["dance"]}}, "recovery.behaviors.0"),
        ({"kind": "movebase", "dwa": {"min_vel_x": 0.6}}, None),  # min above max: model-level check
    ],
)
def test_bad_parameters_are_input_errors_naming_the_field(data, field):
    with pytest.raises(InputError) as info:
        parse_planner_config(data, source="spec.toml")
    assert info.value.exit_code == 2
    assert "spec.toml" in info.value.message
    if field is not None:
        assert f"field '{field}'" in info.value.message


def test_unknown_kind_is_an_input_error():
    with pytest.raises(InputError, match="unknown planner 'rrt'"):
        parse_planner_config({"kind": "rrt"})


def test_configs_are_frozen_and_forbid_extra_keys():
    cfg = MoveBaseConfig()
    with pytest.raises(ValidationError):
        cfg.dwa.sim_time = 2.0
    with pytest.raises(ValidationError):
        APFConfig(kind="apf", nonsense=1)


def test_defaults_round_trip_and_the_bench_sample_counts():
    cfg = parse_planner_config({"kind": "movebase"})
    assert isinstance(cfg, MoveBaseConfig)
    assert (cfg.dwa.vx_samples, cfg.dwa.vth_samples) == (20, 40)
    assert MoveBaseConfig.model_validate(cfg.model_dump()) == cfg
    assert parse_planner_config({"kind": "apf", "k_att": 0.8}) == APFConfig(k_att=0.8)


def test_make_planner_picks_the_policy_class():
    from prsa_cli.planners.planner_policy import APFPolicy, MoveBasePolicy

    assert isinstance(make_planner(APFConfig()), APFPolicy)
    assert isinstance(make_planner(MoveBaseConfig()), MoveBasePolicy)


def test_config_import_is_light():
    code = (
        "import sys; import prsa_cli.planners.config, prsa_cli.planners; "
        "heavy = [m for m in ('numba', 'pymunk', 'torch', 'prsa_cli.planners.dwa') if m in sys.modules]; "
        "print(heavy); sys.exit(1 if heavy else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def test_tuning_configs_take_dotted_keys():
    from prsa_cli.planners.tuning import make_config

    cfg = make_config("movebase", {"dwa.sim_time": 2.5, "global_planner.planner_frequency": 0.0})
    assert isinstance(cfg, MoveBaseConfig)
    assert cfg.dwa.sim_time == 2.5 and cfg.global_planner.planner_frequency == 0.0
    assert cfg.dwa.vx_samples == 20  # the rest stays default
    assert make_config("apf", {"k_rep": 0.02}) == APFConfig(k_rep=0.02)
