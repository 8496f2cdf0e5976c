"""The message conversions of examples/ros2/prsa_nav_node.py, without ROS 2, and its core path:
a 731-beam LaserScan over 190° (the paper's robot) through PolicyRuntime to a command."""

from __future__ import annotations

import importlib.util
import math
import re
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

NODE = Path(__file__).resolve().parents[2] / "examples" / "ros2" / "prsa_nav_node.py"


def _node() -> ModuleType:
    spec = importlib.util.spec_from_file_location("prsa_nav_node", NODE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scan_is_cropped_to_the_policys_field_right_to_left() -> None:
    node = _node()
    n = 1081  # a 270° scanner at 0.25°
    angles = np.linspace(-math.radians(135), math.radians(135), n)
    kept, span = node.scan_ranges(
        angles[0], angles[-1], angles.copy(), 190.0
    )  # the "range" is the angle here
    assert kept.size == int(np.sum(np.abs(angles) <= math.radians(95) + 1e-9))
    assert kept[0] < 0 < kept[-1] and np.all(np.diff(kept) > 0)  # right (negative angle) first
    assert span == pytest.approx(190.0, abs=0.3)


def test_yaw_of_quaternions() -> None:
    node = _node()
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.9):
        assert node.yaw_of(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)) == pytest.approx(yaw)


def test_a_731_beam_scan_drives_the_exported_policy(tmp_path: Path) -> None:
    from prsa_cli.agents.policy_file import read_policy_file
    from prsa_cli.deploy.onnx_policy import export_onnx
    from prsa_cli.deploy.runtime import PolicyRuntime, Sensor
    from tests.deploy.test_onnx_policy import _policy_file

    export_onnx(read_policy_file(_policy_file(tmp_path)), tmp_path / "exported")
    node = _node()
    angles = np.linspace(-math.radians(95), math.radians(95), 731)
    ranges = np.full(731, 3.0)
    ranges[300:330] = 0.6  # an obstacle slightly to the right
    ranges[5] = float("inf")  # no echo
    kept, _span = node.scan_ranges(angles[0], angles[-1], ranges, 190.0)
    runtime = PolicyRuntime.load(tmp_path / "exported", Sensor(kept.size, 190.0, 0.15, 8.0))
    v, w = runtime.act(kept, 0.0, 0.0, 0.0, 2.0, 1.0, 0.1, 0.0)
    assert 0.0 <= v <= 0.5 and -0.8 <= w <= 0.8
    obs = runtime.observe(kept, 0.0, 0.0, 0.0, 2.0, 1.0, 0.1, 0.0)
    assert obs.shape == (44,) and np.all(np.isfinite(obs))


def test_the_runtime_applies_the_shield_of_policy_json(tmp_path: Path) -> None:
    import json

    from prsa_cli.agents.policy_file import read_policy_file
    from prsa_cli.deploy.onnx_policy import export_onnx
    from prsa_cli.deploy.runtime import PolicyRuntime
    from tests.deploy.test_onnx_policy import _policy_file

    export_onnx(read_policy_file(_policy_file(tmp_path)), tmp_path / "exported")
    doc = json.loads((tmp_path / "exported" / "policy.json").read_text())
    assert doc["shield"]["default"] == "off" and doc["shield"]["collision_distance"] == 0.35
    shielded = PolicyRuntime.load(tmp_path / "exported", shield=True)
    plain = PolicyRuntime.load(tmp_path / "exported")
    assert doc["shield"]["margin"] == 0.01
    boxed_in = np.full(190, 0.38)  # walls 0.38 m away all around the front: 0.02 m of room at 0.36 clearance
    v, _ = shielded.act(boxed_in, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0)
    assert v * 0.1 <= 0.02 + 1e-9 and shielded.shield_interventions in (0, 1)
    v_free, w_free = shielded.act(np.full(190, 8.0), 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0)
    assert (v_free, w_free) == plain.act(np.full(190, 8.0), 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0)


def test_policy_json_carries_the_trackers_settings_and_the_runtime_uses_them(tmp_path: Path) -> None:
    import json
    from dataclasses import asdict

    from prsa_cli.agents.policy_file import read_policy_file
    from prsa_cli.deploy.onnx_policy import export_onnx
    from prsa_cli.deploy.runtime import PolicyRuntime
    from prsa_cli.errors import InputError
    from prsa_cli.safety import TrackerConfig
    from tests.deploy.test_onnx_policy import _policy_file

    folder = tmp_path / "exported"
    export_onnx(read_policy_file(_policy_file(tmp_path)), folder)
    path = folder / "policy.json"
    doc = json.loads(path.read_text())
    assert doc["shield"]["tracker"] == asdict(TrackerConfig())  # what the evaluations ran with

    def runtime_with(tracker: object) -> PolicyRuntime:
        changed = json.loads(json.dumps(doc))
        if tracker is None:
            del changed["shield"]["tracker"]
        else:
            changed["shield"]["tracker"] = tracker
        path.write_text(json.dumps(changed))
        return PolicyRuntime.load(folder, shield=True)

    tuned = runtime_with({**doc["shield"]["tracker"], "memory": 7.0, "edge_extent": 0.0})
    assert tuned.shield is not None and tuned.shield.tracker is not None
    assert tuned.shield.tracker.config.memory == 7.0 and tuned.shield.tracker.config.edge_extent == 0.0
    older = runtime_with(None)  # written before the tracker's settings were exported
    assert older.shield is not None and older.shield.tracker is not None
    assert older.shield.tracker.config == TrackerConfig()
    bad_blocks = [
        ({"bogus": 1.0}, "shield.tracker.bogus"),
        ({"memory": "long"}, "shield.tracker.memory"),
        ([1, 2], "shield.tracker"),
    ]
    for bad, named in bad_blocks:
        with pytest.raises(InputError, match=re.escape(f"'{named}'")):
            runtime_with(bad)
    changed = json.loads(json.dumps(doc))
    changed["shield"]["v_samples"] = 6.5
    path.write_text(json.dumps(changed))
    with pytest.raises(InputError, match=re.escape("'shield.v_samples' = 6.5 is not a whole number")):
        PolicyRuntime.load(folder, shield=True)
