"""``policy_from``: a configuration that evaluates another configuration's trained policy.

The paper trains IRSAC+PRSA+R1 once and reports it in Tables 3 and 4 and Figs 10 and 11;
``policy_from`` lets those experiments share the runs instead of training three times.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from tests.cli.conftest import TINY_SPEC
from tests.cli.conftest import invoke as _invoke

SHARED = (
    TINY_SPEC
    + """
[experiments.elsewhere]
extends = "tiny"   # the same env, algorithm and budget; other evaluation worlds
description = "the tiny IRSAC policy, evaluated on another world"
seeds = [0, 1]
evaluation = { envs = ["senv1"], episodes = 2 }

[experiments.elsewhere.training]   # periodic evaluation differs: it does not change the policy
eval_every = 300
eval_envs = ["senv0"]
eval_episodes = 1
checkpoint_every = 300
milestones = []

[[experiments.elsewhere.configurations]]
name = "irsac"
label = "IRSAC (tiny's policy)"
policy_from = "tiny/irsac"
"""
)


@pytest.mark.slow
def test_reused_runs_take_the_policy_and_curves_and_train_nothing(seeded_store: Path, tmp_path: Path) -> None:
    spec = tmp_path / "shared.toml"
    spec.write_text(SHARED)
    out = _invoke("train", str(spec), "--exp", "elsewhere", code=1)  # the source is not trained yet
    assert "takes its policy from tiny/irsac" in out and "--exp tiny --config irsac --seed 0" in out
    assert not [
        r
        for r in json.loads(_invoke("runs", "--json", "--all"))
        if r["experiment"] == "elsewhere" and r["run_type"] == "train"
    ]

    _invoke("train", str(spec), "--exp", "tiny", "--config", "irsac")
    out = _invoke("train", str(spec), "--exp", "elsewhere")
    assert out.count("not trained again") == 2
    rows = json.loads(_invoke("runs", "--json"))
    sources = {r["seed"]: r for r in rows if r["experiment"] == "tiny"}
    reused = {r["seed"]: r for r in rows if r["experiment"] == "elsewhere"}
    assert set(reused) == {"0", "1"} and {r["mode"] for r in reused.values()} == {"reused"}

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{seeded_store / 'mlflow.db'}")
    for seed, row in reused.items():
        run, src = client.get_run(row["run_id"]), client.get_run(sources[seed]["run_id"])
        assert run.data.tags["prsa.policy_from"] == src.info.run_id
        for rel in ("model/final.pt",):
            a = Path(client.download_artifacts(run.info.run_id, rel, str(tmp_path / f"a{seed}")))
            b = Path(client.download_artifacts(src.info.run_id, rel, str(tmp_path / f"b{seed}")))
            assert a.read_bytes() == b.read_bytes()
        hist = sorted(
            (m.step, m.value) for m in client.get_metric_history(run.info.run_id, "charts/episodic_return")
        )
        assert hist and hist == sorted(
            (m.step, m.value) for m in client.get_metric_history(src.info.run_id, "charts/episodic_return")
        )
    assert "already trained" in _invoke(
        "train", str(spec), "--exp", "elsewhere"
    )  # a second call: nothing new

    cost = {(r["experiment"], r["configuration"]): r for r in json.loads(_invoke("cost", "--json"))["rows"]}
    assert cost["elsewhere", "irsac"]["reused"] == 2 and cost["elsewhere", "irsac"]["train_min"] == 0.0
    assert cost["tiny", "irsac"]["trained"] == 2 and cost["tiny", "irsac"]["train_min"] > 0.0

    _invoke("eval", "--exp", "elsewhere")  # on its own evaluation envs
    _invoke("table", "elsewhere", "--spec", str(spec), "--out", str(tmp_path / "t"))
    assert "senv1" in (tmp_path / "t" / "elsewhere.md").read_text()
    resume = CliRunner().invoke(app, ["resume", "--run", reused["0"]["run_id"]])
    assert resume.exit_code == 2 and "nothing to resume" in resume.output


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ('policy_from = "nope/irsac"', "cannot use nope/irsac"),
        ('policy_from = "tiny/apf"', "it is not trained itself"),
        (
            'policy_from = "tiny/irsac"\nalgorithm = { kind = "irsac", batch_size = 16 }',
            "trains with other algorithm",
        ),
        ('policy_from = "tiny/irsac"\ntraining = { total_steps = 600 }', "training.total_steps"),
        ('policy_from = "tiny-irsac"', "policy_from"),
    ],
)
def test_a_bad_policy_from_is_a_spec_error(
    change: str, expected: str, store_dir: Path, tmp_path: Path
) -> None:
    text = SHARED.replace('policy_from = "tiny/irsac"', change)
    if "seeds" in change:
        text = text.replace("seeds = [0, 1]\nenv", "seeds = [5]\nenv")
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    out = _invoke("validate", str(spec), "--exp", "elsewhere", code=2)
    assert expected in out.replace("\n", " ")
    assert not store_dir.exists()


def test_a_seed_the_source_lacks_is_a_spec_error(tmp_path: Path) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text(
        SHARED.replace('label = "IRSAC (tiny\'s policy)"', 'label = "x"').replace(
            'description = "the tiny IRSAC policy, evaluated on another world"\nseeds = [0, 1]',
            'description = "the tiny IRSAC policy, evaluated on another world"\nseeds = [0, 7]',
        )
    )
    out = _invoke("validate", str(spec), "--exp", "elsewhere", code=2)
    assert "has no seed(s) [7]" in out.replace("\n", " ")
