"""Tracked evaluations deployed through the shield or on the map's plan: from the spec
(``evaluation.shield`` / ``evaluation.guide``) or from ``prsa eval --shield/--guide``, tagged
with their variant, and kept out of the tables of configurations deployed otherwise."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from prsa_cli.experiments.spec import load_experiment
from tests.cli.conftest import invoke

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.timeout(600)

SPEC = """
version = 1

[experiments.deployed]
seeds = [0]
env = { world = "train", max_episode_steps = 120 }
algorithm = { kind = "apf" }
training = { total_steps = 10, eval_every = 0, checkpoint_every = 10, milestones = [] }
evaluation = { envs = ["senv1"], episodes = 3 }
report = { metrics = ["SR", "CR"], per_env = true }

[[experiments.deployed.configurations]]
name = "plain"
label = "APF"

[[experiments.deployed.configurations]]
name = "shielded"
label = "APF + shield"
evaluation = { shield = true }
"""


def _client(runs: Path):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=f"sqlite:///{runs / 'mlflow.db'}")


@pytest.mark.slow
def test_shielded_evaluations_are_tagged_and_kept_to_their_configuration(
    seeded_store: Path, tmp_path: Path
) -> None:
    spec = tmp_path / "deployed.toml"
    spec.write_text(SPEC)
    invoke("train", str(spec), "--exp", "deployed")
    invoke("eval", "--exp", "deployed")
    rows = json.loads(invoke("runs", "--json"))
    plain = next(r["run_id"] for r in rows if r["configuration"] == "plain")
    invoke("eval", "--run", plain, "--shield", "on")  # newer, but another deployment than the spec's

    client = _client(seeded_store)
    exp = client.get_experiment_by_name("deployed")
    evals = client.search_runs([exp.experiment_id], filter_string="tags.`prsa.run_type` = 'eval'")
    variants = sorted(
        (e.data.tags["prsa.configuration"], e.data.tags.get("prsa.eval_variant", "")) for e in evals
    )
    assert variants == [("plain", ""), ("plain", "shield"), ("shielded", "shield")]
    for e in evals:
        shielded = e.data.tags.get("prsa.eval_variant") == "shield"
        assert ("senv1/shield_rate" in e.data.metrics) == shielded

    out = tmp_path / "t"
    invoke("table", "deployed", "--spec", str(spec), "--out", str(out))
    with (out / "deployed.csv").open() as fh:
        used = {row["configuration"] for row in csv.DictReader(fh)}
    assert used == {"APF", "APF + shield"}
    from prsa_cli.reporting.eval_sets import collect_eval_sets
    from prsa_cli.tracking.store import Store

    sets, _ = collect_eval_sets(Store.open(create=False), "deployed")
    by_config = {
        s.configuration: client.get_run(s.eval_run).data.tags.get("prsa.eval_variant", "") for s in sets
    }
    assert by_config == {"plain": "", "shielded": "shield"}  # the newer shielded eval of "plain" stays out

    assert "say on or off" in invoke("eval", "--run", plain, "--shield", "maybe", code=2)
    assert "say map" in invoke("eval", "--run", plain, "--guide", "gps", code=2)


def test_the_safety_experiment_deploys_one_policy_four_ways() -> None:
    spec = load_experiment(REPO / "experiments.toml", "safety")
    variants = {c.name: c.evaluation.variant for c in spec.configurations}
    assert variants == {
        "prsa": "",
        "prsa-shield": "shield",
        "prsa-guided": "guide",
        "prsa-guided-shield": "guide+shield",
    }
    assert {c.policy_from for c in spec.configurations} == {"table4/prsa"}
    planners = load_experiment(REPO / "experiments.toml", "safety-movebase")
    assert planners.tracking_name == "safety" and planners.seeds == [0]  # deterministic: one seed
    assert {c.name: c.evaluation.variant for c in planners.configurations} == {
        "movebase": "",
        "movebase-shield": "shield",
    }
    assert planners.configurations[0].evaluation.envs == spec.configurations[0].evaluation.envs
    labels = [s.label for s in spec.configurations[0].evaluation.envs]
    assert labels[:7] == ["senv0", "senv1", "senv2", "senv3", "S", "D1", "D2"] and len(labels) == 12
    # the deployment is not part of a plain configuration's spec: older spec hashes stay valid
    plain = spec.configurations[0].evaluation.model_dump()
    assert "shield" not in plain and "guide" not in plain
