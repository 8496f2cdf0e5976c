"""Experiment specs: a TOML file resolved into frozen, validated pydantic models.

File layout (see ``docs/cli.md`` and ``experiments.toml``)::

    version = 1
    [defaults]                  # shared by every experiment of the file
    seeds = [0, 1, 2]
    env = { world = "train", max_episode_steps = 500 }
    observation = { kind = "prsa" }
    ...
    [experiments.table3]        # one entry per experiment
    description = "..."
    extends = "other"           # optional: start from another experiment's entry
    report = { metrics = ["SR", "CR", "LR", "MNR"] }
    [[experiments.table3.configurations]]
    name = "irsac-r1"
    algorithm = { kind = "irsac" }

A configuration is resolved by deep-merging, in order: ``[defaults]``, the entries
of the ``extends`` chain, the experiment's entry, the configuration's entry, and the
``--set key.path=value`` overrides. Tables merge key by key, except that a table
whose ``kind`` changes (say ``algorithm.kind`` from ``irsac`` to ``apf``) replaces
the inherited one, so fields of another strategy never leak in; arrays replace.

Validation is complete before anything is run or written: TOML syntax, unknown keys,
types, ranges, NaN/inf, unknown strategies and worlds, and world/map files (which
are loaded). Every problem is reported with the file, the key path *in the file*
where the value was written, the message and the value given (:class:`SpecError`,
exit code 2).

The package: :mod:`.models` (the pydantic models and the spec's vocabulary),
:mod:`.problems` (located problems and :class:`SpecError`), :mod:`.layers` (the layering,
shorthands, ``--set`` parsing, the NaN scan) and :mod:`.loader` (:func:`load_experiment` as a
sequence of named steps). Hashing and flattening for MLflow live in
:mod:`prsa_cli.tracking.params`; they are re-exported here for existing imports.
"""

from prsa_cli.experiments.spec.layers import Layers, nest, nonfinite, normalize, parse_override
from prsa_cli.experiments.spec.loader import (
    experiment_names,
    load_experiment,
    load_run_spec,
    read_toml,
    spec_json_schema,
)
from prsa_cli.experiments.spec.models import (
    CONFIG_KEYS,
    DEFAULT_METRICS,
    MAX_SEED,
    METRICS,
    NAME_RE,
    SPEC_VERSION,
    STRATEGY_KEYS,
    WORLD_SUFFIXES,
    BuiltinWorld,
    ConfigurationSpec,
    EnvSpec,
    EvaluationSpec,
    ExperimentSpec,
    KeyPath,
    MetricName,
    ReportSpec,
    RunSpec,
    Scenario,
    TrainingSpec,
    WorldFile,
    world_ref,
)
from prsa_cli.experiments.spec.problems import SpecError, SpecProblem, error_message, key_path
from prsa_cli.tracking.params import canonical_json, flatten, sha256_json, spec_hash, to_toml

__all__ = [
    "CONFIG_KEYS",
    "DEFAULT_METRICS",
    "MAX_SEED",
    "METRICS",
    "NAME_RE",
    "SPEC_VERSION",
    "STRATEGY_KEYS",
    "WORLD_SUFFIXES",
    "BuiltinWorld",
    "ConfigurationSpec",
    "EnvSpec",
    "EvaluationSpec",
    "ExperimentSpec",
    "KeyPath",
    "Layers",
    "MetricName",
    "ReportSpec",
    "RunSpec",
    "Scenario",
    "SpecError",
    "SpecProblem",
    "TrainingSpec",
    "WorldFile",
    "canonical_json",
    "error_message",
    "experiment_names",
    "flatten",
    "key_path",
    "load_experiment",
    "load_run_spec",
    "nest",
    "nonfinite",
    "normalize",
    "parse_override",
    "read_toml",
    "sha256_json",
    "spec_hash",
    "spec_json_schema",
    "to_toml",
    "world_ref",
]
