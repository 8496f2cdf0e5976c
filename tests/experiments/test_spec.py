"""Spec resolution: layering, overrides, provenance of errors, hashing, the shipped experiments.toml."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from prsa_cli.experiments.spec import (
    ExperimentSpec,
    RunSpec,
    SpecError,
    canonical_json,
    experiment_names,
    flatten,
    load_experiment,
    load_run_spec,
    parse_override,
    spec_json_schema,
    to_toml,
)

REPO = Path(__file__).resolve().parents[2]
EXPERIMENTS = REPO / "experiments.toml"

LAYERED = """
version = 1

[defaults]
seeds = [0, 1]
algorithm = { kind = "irsac", batch_size = 64, icm_lambda = 0.5 }
training = { total_steps = 1000, eval_every = 100 }
evaluation = { envs = ["senv0"], episodes = 4 }

[experiments.base]
description = "base"
training = { total_steps = 2000 }

[[experiments.base.configurations]]
name = "keep"

[[experiments.base.configurations]]
name = "swap"
algorithm = { kind = "apf", k_att = 0.9 }

[[experiments.base.configurations]]
name = "tweak"
algorithm = { kind = "irsac", icm_sigma = 0.7 }

[experiments.child]
extends = "base"
seeds = [5]
evaluation = { envs = ["train", "denv0@0.4"] }
"""


@pytest.fixture
def layered(tmp_path: Path) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(LAYERED)
    return path


def test_layers_merge_key_by_key(layered: Path) -> None:
    spec = load_experiment(layered, "base")
    keep, swap, tweak = spec.configurations
    assert spec.seeds == [0, 1]
    assert keep.training.total_steps == 2000  # experiment overrides defaults
    assert keep.training.eval_every == 100  # ... key by key
    assert keep.algorithm.kind == "irsac" and keep.algorithm.batch_size == 64
    assert keep.algorithm.icm_lambda == 0.5
    # same kind: merged; a new kind replaces the inherited table (no irsac keys leak into apf)
    assert tweak.algorithm.icm_sigma == 0.7 and tweak.algorithm.icm_lambda == 0.5  # type: ignore[union-attr]
    assert swap.algorithm.kind == "apf" and swap.algorithm.k_att == 0.9
    assert swap.evaluation_only and not keep.evaluation_only


def test_extends_and_array_replacement(layered: Path) -> None:
    spec = load_experiment(layered, "child")
    assert spec.seeds == [5]
    assert [c.name for c in spec.configurations] == ["keep", "swap", "tweak"]
    envs = spec.configurations[0].evaluation.envs
    assert [e.label for e in envs] == ["train", "denv0@0.4"]
    assert envs[1].world.ref == "denv0" and envs[1].dynamic_speed == 0.4
    assert spec.configurations[0].evaluation.episodes == 4


def test_overrides_seeds_and_configuration_filter(layered: Path) -> None:
    spec = load_experiment(
        layered,
        "base",
        overrides=["training.total_steps=50", "evaluation.envs=['train']", "observation.kind=ln"],
        seeds=[7, 8, 9],
        configurations=["keep"],
    )
    (config,) = spec.configurations
    assert config.training.total_steps == 50
    assert [e.label for e in config.evaluation.envs] == ["train"]
    assert config.observation.kind == "ln"
    assert spec.seeds == [7, 8, 9]


def test_errors_point_into_the_file(layered: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(LAYERED.replace('name = "tweak"', 'name = "tweak"\ntraining = { total_steps = -1 }'))
    with pytest.raises(SpecError) as err:
        load_experiment(bad, "child")
    (problem,) = err.value.problems
    # the value was written in base's third configuration, although 'child' was resolved
    assert problem.key == "experiments.base.configurations[2].training.total_steps"
    assert problem.value == -1
    with pytest.raises(SpecError) as err:
        load_experiment(layered, "base", overrides=["training.eval_every=-4"])
    assert {p.key for p in err.value.problems} == {"--set training.eval_every=-4"}


def test_all_problems_are_reported_at_once(layered: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(
        LAYERED.replace("episodes = 4", "episodes = 0").replace(
            'kind = "apf", k_att = 0.9', 'kind = "apf", k_att = -1'
        )
    )
    with pytest.raises(SpecError) as err:
        load_experiment(bad, "base")
    keys = {p.key for p in err.value.problems}
    assert "defaults.evaluation.episodes" in keys
    assert "experiments.base.configurations[1].algorithm.k_att" in keys


@pytest.mark.parametrize(
    ("text", "parts", "value"),
    [
        ("training.total_steps=1000", ["training", "total_steps"], 1000),
        ("observation.kind=raw", ["observation", "kind"], "raw"),
        ("env.goal_radius=0.25", ["env", "goal_radius"], 0.25),
        ("seeds=[1, 2]", ["seeds"], [1, 2]),
        ('description="a b"', ["description"], "a b"),
        ("algorithm.autotune_alpha=false", ["algorithm", "autotune_alpha"], False),
    ],
)
def test_parse_override(text: str, parts: list[str], value: object) -> None:
    assert parse_override(text) == (parts, value)


def test_spec_hash_is_canonical_and_round_trips(layered: Path) -> None:
    run = load_experiment(layered, "base").runs()[0]
    again = load_experiment(layered, "base").runs()[0]
    assert run.spec_hash == again.spec_hash
    assert len(run.spec_hash) == 64
    import hashlib

    expected = hashlib.sha256(canonical_json(run.model_dump(mode="json")).encode()).hexdigest()
    assert run.spec_hash == expected
    restored = load_run_spec(run.model_dump_json())
    assert restored == run and restored.spec_hash == run.spec_hash
    # a different seed or value changes the hash; the config hash ignores the seed
    seed1 = load_experiment(layered, "base").runs()[1]
    assert seed1.seed == 1 and seed1.spec_hash != run.spec_hash and seed1.config_hash == run.config_hash
    changed = load_experiment(layered, "base", overrides=["training.total_steps=2001"]).runs()[0]
    assert changed.spec_hash != run.spec_hash
    # the TOML artifact parses back to the same spec
    import tomllib

    assert RunSpec.model_validate(tomllib.loads(to_toml(run))).spec_hash == run.spec_hash


def test_specs_are_frozen(layered: Path) -> None:
    spec = load_experiment(layered, "base")
    with pytest.raises(Exception):  # noqa: B017 - pydantic's ValidationError for a frozen model
        spec.seeds = [3]  # type: ignore[misc]


def test_flatten_for_mlflow_params() -> None:
    flat = flatten({"a": {"b": 1, "c": [1, 2]}, "d": None, "e": "x"})
    assert flat == {"a.b": "1", "a.c": "[1, 2]", "d": "null", "e": "x"}


def test_schema_describes_every_strategy() -> None:
    schema = spec_json_schema()
    text = json.dumps(schema)
    for kind in (
        "irsac",
        "sac",
        "td3",
        "apf",
        "movebase",
        "prsa",
        "raw",
        "ln",
        "rec",
        "r1",
        "r2",
        "r3",
        "sacsp",
    ):
        assert f'"{kind}"' in text
    assert schema["properties"]["seeds"]["type"] == "array"
    assert "additionalProperties" in json.dumps(schema["$defs"]["TrainingSpec"])


# ----------------------------------------------------------------------- experiments.toml
def test_every_paper_experiment_is_declared_and_valid() -> None:
    names = experiment_names(EXPERIMENTS)
    assert {"table3", "table4", "fig7", "fig8", "fig9", "fig10", "fig11", "quickstart"} <= set(names)
    for name in names:
        spec = load_experiment(EXPERIMENTS, name)
        assert spec.seeds
        for config in spec.configurations:
            assert config.evaluation_only or config.training.total_steps <= 300_000


def test_a_configuration_keeps_its_place_in_the_file_when_others_are_filtered_out() -> None:
    # `prsa sweep -c sac-r3` trains one configuration; its table row still comes sixth
    whole = load_experiment(EXPERIMENTS, "table3")
    names = [c.name for c in whole.configurations]
    assert [whole.position(n) for n in names] == list(range(len(names)))
    some = load_experiment(EXPERIMENTS, "table3", configurations=["sac-r3", "irsac-r2"])
    assert [c.name for c in some.configurations] == ["irsac-r2", "sac-r3"]
    assert some.position("sac-r3") == names.index("sac-r3") == 5
    assert some.position("irsac-r2") == names.index("irsac-r2") == 1
    assert some.model_dump() == some.model_copy().model_dump()  # the place is no spec field


def test_table3_is_irsac_and_sac_times_three_rewards() -> None:
    spec = load_experiment(EXPERIMENTS, "table3")
    pairs = {(c.algorithm.kind, c.reward.kind) for c in spec.configurations}
    assert pairs == {(a, r) for a in ("irsac", "sac") for r in ("r1", "r2", "r3")}
    assert all(c.observation.kind == "prsa" and c.env.world.ref == "train" for c in spec.configurations)
    assert [e.label for e in spec.configurations[0].evaluation.envs] == ["senv0", "senv1", "senv2", "senv3"]
    assert spec.report.metrics == ["SR", "CR", "LR", "MNR"]


def test_table4_is_four_states_with_three_repeats() -> None:
    spec = load_experiment(EXPERIMENTS, "table4")
    assert [c.observation.kind for c in spec.configurations] == ["raw", "ln", "rec", "prsa"]
    assert all(c.algorithm.kind == "irsac" and c.reward.kind == "r1" for c in spec.configurations)
    config = spec.configurations[0]
    assert [e.label for e in config.evaluation.envs] == ["senv1", "senv2", "senv3"]
    assert config.evaluation.repeats == 3
    assert spec.report.metrics == ["SR", "CR", "LR", "MNS"] and spec.report.per_env


def test_fig10_compares_six_methods_on_three_speeds() -> None:
    spec = load_experiment(EXPERIMENTS, "fig10")
    kinds = [c.algorithm.kind for c in spec.configurations]
    assert kinds == ["irsac", "apf", "movebase", "sac", "sac", "td3"]
    envs = spec.configurations[0].evaluation.envs
    assert [(e.label, e.world.ref, e.dynamic_speed) for e in envs] == [
        ("S", "denv0", 0.0),
        ("D1", "denv0", 0.2),
        ("D2", "denv0", 0.4),
    ]


@pytest.mark.parametrize(
    ("figure", "source"), [("fig7", "table3"), ("fig8", "table4"), ("fig9", "table4"), ("fig11", "fig10")]
)
def test_figures_share_the_runs_of_their_experiment(figure: str, source: str) -> None:
    fig = load_experiment(EXPERIMENTS, figure)
    src = load_experiment(EXPERIMENTS, source)
    assert fig.tracking_name == source
    assert [r.spec_hash for r in fig.runs()] == [r.spec_hash for r in src.runs()]


def test_quickstart_is_small() -> None:
    spec: ExperimentSpec = load_experiment(EXPERIMENTS, "quickstart")
    learned = [c for c in spec.configurations if not c.evaluation_only]
    assert learned and all(c.training.total_steps <= 5000 for c in learned)
    assert any(c.evaluation_only for c in spec.configurations)
