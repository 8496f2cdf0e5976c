"""Table 5 and Fig. 12: the paper's real-robot missions as an experiment.

The committed experiment is checked against the paper's setup (section 5.5), the maps against
their originals, mission waypoints in spec files are validated before any run exists, and a
small mission experiment goes through train → eval → table → Fig. 12 in a fresh store.
"""

from __future__ import annotations

import csv
import hashlib
import math
from pathlib import Path

import pytest
import yaml

from prsa_cli.experiments.spec import load_experiment
from tests.cli.conftest import invoke

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.timeout(600)


def test_table5_is_the_real_robot_setup_of_section_5_5() -> None:
    spec = load_experiment(REPO / "experiments.toml", "table5")
    names = [c.name for c in spec.configurations]
    assert names == ["prsa", "rec", "ln", "raw", "movebase"]
    for config in spec.configurations[:4]:  # the Table 4 policies, not trained again
        assert config.policy_from == f"table4/{config.name}"
        assert config.observation.kind == config.name
    assert spec.configurations[4].algorithm.kind == "movebase"
    labels = [s.label for s in spec.configurations[0].evaluation.envs]
    assert labels[:2] == ["RE1", "RE2"]
    for scenario in spec.configurations[0].evaluation.envs:
        assert scenario.lidar_beams == 731  # 190 deg at 0.26 deg
        assert math.isclose(190 / (scenario.lidar_beams - 1), 0.26, abs_tol=0.001)
        assert scenario.v_cap == 0.25
        assert scenario.waypoints is not None and len(scenario.waypoints) >= 6
        assert scenario.waypoints[0] == scenario.waypoints[-1]  # the mission returns to its start
        assert Path(scenario.world.ref).is_relative_to(REPO / "maps")
    assert spec.report.metrics == ["SR", "CR", "MNS", "MND", "MNT"]
    fig12 = load_experiment(REPO / "experiments.toml", "fig12")
    assert fig12.tracking_name == "table5"


@pytest.mark.parametrize(
    ("folder", "original", "scale"),
    [("re1_dense", "nav2_tb3_sandbox", 2.0), ("re2_narrow", "mrpb_narrow_graph", 1.5)],
)
def test_the_mission_maps_are_the_originals_scaled(folder: str, original: str, scale: float) -> None:
    here = yaml.safe_load((REPO / "maps" / folder / "map.yaml").read_text())
    source_dir = REPO / "tests" / "data" / "maps" / original
    source = yaml.safe_load(next(source_dir.glob("*.yaml")).read_text())
    image = (REPO / "maps" / folder / here["image"]).read_bytes()
    original_image = (source_dir / source["image"]).read_bytes()
    assert hashlib.sha256(image).digest() == hashlib.sha256(original_image).digest()
    assert here["resolution"] == pytest.approx(source["resolution"] * scale)
    assert here["origin"] == pytest.approx([v * scale for v in source["origin"][:2]] + [source["origin"][2]])
    for key in ("negate", "occupied_thresh", "free_thresh"):
        assert here[key] == source[key]
    licences = {p.name for p in (REPO / "maps").glob("LICENSE-*")}
    assert licences == {"LICENSE-MRPB-CC0.txt", "LICENSE-navigation2-Apache-2.0.txt"}


MISSION_SPEC = """
version = 1

[experiments.loop]
seeds = [0]
env = {{ world = "train", max_episode_steps = 80 }}
algorithm = {{ kind = "apf" }}
training = {{ total_steps = 10, eval_every = 0, checkpoint_every = 10, milestones = [] }}
report = {{ metrics = ["SR", "CR", "MNS", "MND", "MNT"], per_env = true }}

[experiments.loop.evaluation]
episodes = 1

[[experiments.loop.evaluation.envs]]
label = "LOOP"
world = "senv1"
lidar_beams = 731
v_cap = 0.25
max_episode_steps = 800
waypoints = {points}

[[experiments.loop.configurations]]
name = "apf"
label = "APF"

[[experiments.loop.configurations]]
name = "hurried"
label = "APF, 10 steps a leg"

[[experiments.loop.configurations.evaluation.envs]]
label = "LOOP"
world = "senv1"
lidar_beams = 731
v_cap = 0.25
max_episode_steps = 10
waypoints = {points}
"""


def _spec(tmp_path: Path, points: str) -> Path:
    path = tmp_path / "loop.toml"
    path.write_text(MISSION_SPEC.format(points=points))
    return path


def test_waypoints_in_a_spec_file_are_validated_before_any_run(store_dir: Path, tmp_path: Path) -> None:
    good = _spec(tmp_path, "[[1, 1], [5, 1], [5, 5], [1, 1]]")
    assert "LOOP" in invoke("validate", str(good), "--exp", "loop")

    out = invoke("train", str(_spec(tmp_path, "[[1, 1], [5, 1, 0], [1, 1]]")), "--exp", "loop", code=2)
    assert "waypoints" in out and "waypoint 2 has 3 value(s)" in out and "[x, y]" in out
    out = invoke("train", str(_spec(tmp_path, "[[1, 1], [40, 1], [1, 1]]")), "--exp", "loop", code=2)
    assert "experiments.loop.evaluation.envs[0].waypoints" in " ".join(out.split())
    assert "waypoint 2 (40, 1) is off the map" in " ".join(out.split())
    assert not store_dir.exists()  # refused before a store or a run was created


def test_a_mission_experiment_gives_table5_and_figure12(seeded_store: Path, tmp_path: Path) -> None:
    spec = _spec(tmp_path, "[[1, 1], [5, 1], [5, 5], [1, 1]]")
    invoke("train", str(spec), "--exp", "loop")
    invoke("eval", "--exp", "loop")
    out_dir = tmp_path / "reports"
    invoke("table", "loop", "--spec", str(spec), "--out", str(out_dir))
    with (out_dir / "loop.csv").open() as fh:
        cells = {(row["configuration"], row["metric"]): row for row in csv.DictReader(fh)}
    assert {row["env"] for row in cells.values()} == {"LOOP"}
    assert float(cells["APF", "SR"]["mean"]) == 100.0  # three legs, all reached (tests/cli/test_mission.py)
    assert float(cells["APF, 10 steps a leg", "SR"]["mean"]) == 0.0  # each leg out of time, then placed
    assert float(cells["APF", "MND"]["mean"]) > 4.0  # legs of 4, 4 and 5.7 m in a straight line

    figure = tmp_path / "fig12.png"
    invoke("figure", "12", "--exp", "loop", "--out", str(figure))
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with figure.with_suffix(".csv").open() as fh:
        legs = list(csv.DictReader(fh))
    assert [(r["configuration"], r["leg"], r["outcome"]) for r in legs] == [
        ("APF", "1", "success"),
        ("APF", "2", "success"),
        ("APF", "3", "success"),
        ("APF, 10 steps a leg", "1", "lost"),
        ("APF, 10 steps a leg", "2", "lost"),
        ("APF, 10 steps a leg", "3", "lost"),
    ]
    assert [r["intervention"] for r in legs] == ["False"] * 3 + ["True"] * 3
    assert all(float(r["path_m"]) > 0 for r in legs[:3])
