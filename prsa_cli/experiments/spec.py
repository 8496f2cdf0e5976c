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
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from prsa_cli.errors import InputError
from prsa_cli.experiments.components import (
    DEFAULT_ALGORITHM,
    DEFAULT_OBSERVATION,
    DEFAULT_REWARD,
    AlgorithmConfig,
    ObservationConfig,
    RewardConfig,
    builtin_worlds,
    check_world,
    is_planner,
)

SPEC_VERSION = 1
CONFIG_KEYS = ("env", "observation", "reward", "algorithm", "training", "evaluation")
STRATEGY_KEYS = ("observation", "reward", "algorithm")
WORLD_SUFFIXES = (".toml", ".yaml", ".yml")
METRICS = ("SR", "CR", "LR", "MNR", "MNS", "R_Ae", "MND", "MNT")
MetricName = Literal["SR", "CR", "LR", "MNR", "MNS", "R_Ae", "MND", "MNT"]
DEFAULT_METRICS: tuple[MetricName, ...] = ("SR", "CR", "LR", "MNR")
NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}$"
MAX_SEED = 2**31 - 1

KeyPath = tuple[str | int, ...]


# =========================================================================== models
class _Strict(BaseModel):
    """Base of the spec's own models: no unknown keys, no coercion, no NaN/inf, immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


class BuiltinWorld(_Strict):
    """One of the simulator's named worlds (``prsa worlds list``)."""

    kind: Literal["builtin"] = "builtin"
    name: str

    @field_validator("name")
    @classmethod
    def _known(cls, name: str) -> str:
        names = builtin_worlds()
        if name not in names:
            raise ValueError(
                f"unknown world '{name}': the builtin worlds are {', '.join(names)}; a world file must "
                f"end in {', '.join(WORLD_SUFFIXES)}"
            )
        return name

    @property
    def ref(self) -> str:
        return self.name


class WorldFile(_Strict):
    """A world TOML file or a ROS map_server YAML; relative paths are relative to the spec file."""

    kind: Literal["file"] = "file"
    path: str

    @field_validator("path")
    @classmethod
    def _exists(cls, path: str, info: ValidationInfo) -> str:
        base = (info.context or {}).get("base_dir")
        candidate = Path(path).expanduser()
        if not candidate.is_absolute() and base is not None:
            candidate = Path(base) / candidate
        if not candidate.is_file():
            raise ValueError(f"world file not found: {candidate}")
        if candidate.suffix.lower() not in WORLD_SUFFIXES:
            raise ValueError(f"a world file must end in {', '.join(WORLD_SUFFIXES)}")
        return str(candidate.resolve())

    @property
    def ref(self) -> str:
        return self.path


WorldRef = Annotated[BuiltinWorld | WorldFile, Field(discriminator="kind")]


def world_ref(value: Any) -> Any:
    """``"train"`` → builtin world, ``"maps/x.yaml"`` → world file; tables pass through."""
    if isinstance(value, str):
        if value.lower().endswith(WORLD_SUFFIXES) or "/" in value:
            return {"kind": "file", "path": value}
        return {"kind": "builtin", "name": value}
    return value


class EnvSpec(_Strict):
    """Parameters of the navigation env (``prsa/MaplessNav-v0``) used for training."""

    world: WorldRef = BuiltinWorld(name="train")
    max_episode_steps: int = Field(500, ge=1, le=1_000_000, description="T_max [steps]")
    goal_radius: float | None = Field(None, gt=0.0, le=10.0, description="[m]; None = the env's default")
    lidar_noise: float = Field(0.0, ge=0.0, le=1.0, description="std of the LiDAR range noise [m]")
    dynamic_speed: float | None = Field(
        None, ge=0.0, le=5.0, description="speed of dynamic obstacles [m/s]; None = the world's own"
    )

    @field_validator("world", mode="before")
    @classmethod
    def _world(cls, value: Any) -> Any:
        return world_ref(value)


class Scenario(_Strict):
    """An evaluation scenario: a world, optionally at another dynamic-obstacle speed.

    Shorthands: ``"senv1"`` and ``"denv0@0.2"`` (world ``denv0`` with obstacles at 0.2 m/s).
    """

    label: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.@+-]{0,63}$")
    world: WorldRef
    dynamic_speed: float | None = Field(None, ge=0.0, le=5.0, description="[m/s]")

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, value: Any) -> Any:
        if isinstance(value, str):
            world, _, speed = value.partition("@")
            out: dict[str, Any] = {"label": value, "world": world}
            if speed:
                try:
                    out["dynamic_speed"] = float(speed)
                except ValueError:
                    raise ValueError(f"'{value}': the speed after '@' must be a number in m/s") from None
            return out
        if isinstance(value, Mapping) and "label" not in value and isinstance(value.get("world"), str):
            given = value.get("dynamic_speed")
            label = str(value["world"]) + (f"@{given}" if given is not None else "")
            return {"label": label, **value}
        return value

    @field_validator("world", mode="before")
    @classmethod
    def _world(cls, value: Any) -> Any:
        return world_ref(value)


def _unique_labels(scenarios: list[Scenario]) -> list[Scenario]:
    labels = [s.label for s in scenarios]
    dupes = sorted({x for x in labels if labels.count(x) > 1})
    if dupes:
        raise ValueError(f"duplicate scenario label(s) {', '.join(dupes)}")
    return scenarios


class TrainingSpec(_Strict):
    """Step budget, periodic evaluation and checkpointing of one training run."""

    total_steps: int = Field(ge=1, le=100_000_000, description="env steps of training")
    eval_every: int = Field(
        10_000, ge=0, le=100_000_000, description="env steps between evaluations; 0 = never"
    )
    eval_envs: list[Scenario] = Field(
        default_factory=lambda: [Scenario(label="train", world=BuiltinWorld(name="train"))],
        min_length=1,
        max_length=32,
    )
    eval_episodes: int = Field(20, ge=1, le=10_000, description="fixed tasks per periodic evaluation")
    checkpoint_every: int = Field(
        10_000, ge=1, le=100_000_000, description="env steps between local checkpoints"
    )
    milestones: list[Annotated[int, Field(ge=1, le=100_000_000)]] = Field(
        default_factory=list,
        max_length=100,
        description="steps whose checkpoint is uploaded (the final one is)",
    )
    keep_checkpoints: int = Field(3, ge=1, le=100, description="local rolling checkpoints kept")

    @field_validator("eval_envs")
    @classmethod
    def _unique(cls, envs: list[Scenario]) -> list[Scenario]:
        return _unique_labels(envs)

    @model_validator(mode="after")
    def _check(self) -> TrainingSpec:
        late = [m for m in self.milestones if m > self.total_steps]
        if late:
            raise ValueError(f"milestones {late} lie beyond total_steps = {self.total_steps}")
        return self


class EvaluationSpec(_Strict):
    """What ``prsa eval`` runs: each scenario's fixed, seeded task list with the deterministic policy."""

    envs: list[Scenario] = Field(min_length=1, max_length=64)
    episodes: int = Field(100, ge=1, le=100_000, description="tasks per scenario")
    task_seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the fixed task lists")
    repeats: int = Field(1, ge=1, le=100, description="times each task list is run (the paper's Table 4: 3)")

    @field_validator("envs")
    @classmethod
    def _unique(cls, envs: list[Scenario]) -> list[Scenario]:
        return _unique_labels(envs)


class ReportSpec(_Strict):
    """How ``prsa table`` / ``prsa figure`` aggregate this experiment's runs."""

    metrics: list[MetricName] = Field(default_factory=lambda: list(DEFAULT_METRICS), min_length=1)
    per_env: bool = Field(False, description="one row per (configuration, env) instead of pooling the envs")
    bootstrap: int = Field(2000, ge=100, le=100_000, description="bootstrap resamples for the IQM CI")
    ci: float = Field(0.95, gt=0.5, lt=1.0, description="confidence level of the IQM interval")
    bootstrap_seed: int = Field(0, ge=0, le=MAX_SEED)
    window: int = Field(12, ge=1, le=10_000, description="episodes per point of the training curves (Fig. 7)")


class ConfigurationSpec(_Strict):
    """One trained (or evaluated) configuration: env, state, reward, algorithm, budgets."""

    name: str = Field(pattern=NAME_RE)
    label: str | None = Field(None, min_length=1, max_length=64, description="display name in tables")
    env: EnvSpec = EnvSpec()
    observation: ObservationConfig = DEFAULT_OBSERVATION
    reward: RewardConfig = DEFAULT_REWARD
    algorithm: AlgorithmConfig = DEFAULT_ALGORITHM
    training: TrainingSpec
    evaluation: EvaluationSpec

    @property
    def display(self) -> str:
        return self.label or self.name

    @property
    def evaluation_only(self) -> bool:
        """Classical planners are not trained: ``prsa train`` records an evaluation-only run."""
        return is_planner(self.algorithm)


class ExperimentSpec(_Strict):
    """One experiment, resolved: every configuration × every seed."""

    name: str = Field(pattern=NAME_RE)
    description: str = Field("", max_length=2000)
    mlflow_experiment: str | None = Field(
        None,
        pattern=NAME_RE,
        description="MLflow experiment the runs go to (default: the experiment's name). Experiments that "
        "share it and resolve to the same run spec share their runs: fig7 draws on table3's.",
    )
    seeds: list[Annotated[int, Field(ge=0, le=MAX_SEED)]] = Field(min_length=1, max_length=1000)
    report: ReportSpec = ReportSpec()
    configurations: list[ConfigurationSpec] = Field(min_length=1, max_length=1000)

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, seeds: list[int]) -> list[int]:
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds {seeds} contain duplicates")
        return seeds

    @field_validator("configurations")
    @classmethod
    def _unique_names(cls, configurations: list[ConfigurationSpec]) -> list[ConfigurationSpec]:
        names = [c.name for c in configurations]
        dupes = sorted({x for x in names if names.count(x) > 1})
        if dupes:
            raise ValueError(f"duplicate configuration name(s): {', '.join(dupes)}")
        return configurations

    @property
    def tracking_name(self) -> str:
        return self.mlflow_experiment or self.name

    def runs(self) -> list[RunSpec]:
        """Every (configuration, seed) of the experiment, configuration-major."""
        return [
            RunSpec(experiment=self.tracking_name, seed=seed, configuration=config)
            for config in self.configurations
            for seed in self.seeds
        ]


class RunSpec(_Strict):
    """The frozen spec of one run: one configuration at one seed. Its hash identifies it."""

    experiment: str = Field(pattern=NAME_RE)
    seed: int = Field(ge=0, le=MAX_SEED)
    configuration: ConfigurationSpec

    @property
    def spec_hash(self) -> str:
        return spec_hash(self)

    @property
    def config_hash(self) -> str:
        """Identifies the configuration independent of the seed (the MLflow parent run)."""
        return sha256_json(
            {"experiment": self.experiment, "configuration": self.configuration.model_dump(mode="json")}
        )


# =========================================================================== hashing / params
def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def sha256_json(obj: Any) -> str:
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()


def spec_hash(model: BaseModel) -> str:
    """sha256 of the canonical JSON (sorted keys, no spaces) of the resolved model."""
    return sha256_json(model.model_dump(mode="json"))


def flatten(obj: Any, prefix: str = "") -> dict[str, str]:
    """``{"a": {"b": 1}}`` → ``{"a.b": "1"}``; arrays become JSON text (MLflow params are strings)."""
    out: dict[str, str] = {}
    if isinstance(obj, Mapping):
        for key, value in obj.items():
            out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(obj, list | tuple):
        out[prefix] = json.dumps(obj)
    else:
        out[prefix] = "null" if obj is None else str(obj)
    return out


def to_toml(model: BaseModel) -> str:
    """The model as TOML (``None`` fields are left out: TOML has no null)."""
    import tomli_w

    return tomli_w.dumps(model.model_dump(mode="json", exclude_none=True))


# =========================================================================== errors
class SpecProblem:
    """One problem of a spec: where (file and key path), what, and the value given."""

    def __init__(self, file: str, key: str, message: str, value: Any = None, has_value: bool = False) -> None:
        self.file, self.key, self.message, self.value, self.has_value = file, key, message, value, has_value

    def __str__(self) -> str:
        given = f" (value given: {_short(self.value)})" if self.has_value else ""
        where = f"{self.key}: " if self.key else ""
        return f"{where}{self.message}{given}"

    def as_json(self) -> dict[str, Any]:
        return {"file": self.file, "key": self.key, "message": self.message, "value": _short(self.value)}


class SpecError(InputError):
    """An invalid spec: one readable report of every problem (exit code 2)."""

    def __init__(self, file: str, problems: Sequence[SpecProblem], context: str = "") -> None:
        self.file = file
        self.problems = list(problems)
        head = f"invalid spec {file}{f' ({context})' if context else ''}"
        if len(self.problems) == 1:
            text = f"{head}: {self.problems[0]}"
        else:
            text = head + f": {len(self.problems)} problems:\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(text)


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def key_path(path: Iterable[str | int]) -> str:
    """``("experiments", "t3", "configurations", 0)`` → ``experiments.t3.configurations[0]``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = part if re.fullmatch(r"[A-Za-z0-9_-]+", part) else json.dumps(part)
            out += f".{text}" if out else text
    return out


# =========================================================================== reading
def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a missing file or a syntax error is an :class:`InputError`."""
    shown = str(path)
    if not path.exists():
        raise SpecError(shown, [SpecProblem(shown, "", "file not found. Fix: check the path")])
    if not path.is_file():
        raise SpecError(shown, [SpecProblem(shown, "", "not a file")])
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(shown, [SpecProblem(shown, "", f"cannot be read: {exc}")]) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(shown, [SpecProblem(shown, "", f"TOML syntax error: {exc}")]) from None


# =========================================================================== layering
class _Layers:
    """Deep-merges dict layers and remembers, for each key, where in the file it was written."""

    def __init__(self) -> None:
        self.data: dict[str, Any] = {}
        self.origins: dict[KeyPath, str] = {}

    def add(self, layer: Mapping[str, Any], origin: KeyPath | str, at: KeyPath = ()) -> None:
        target = self.data
        for part in at:
            target = target.setdefault(str(part), {})
        self._merge(target, layer, at, origin)

    def _merge(
        self, dst: dict[str, Any], src: Mapping[str, Any], path: KeyPath, origin: KeyPath | str
    ) -> None:
        for key, value in src.items():
            here = (*path, key)
            where: KeyPath | str = (*origin, key) if isinstance(origin, tuple) else origin
            old = dst.get(key)
            if isinstance(value, Mapping) and isinstance(old, dict):
                if "kind" in value and old.get("kind") != value["kind"]:
                    self._forget(here)
                    dst[key] = {}
                self._merge(dst[key], value, here, where)
            else:
                self._forget(here)
                dst[key] = copy.deepcopy(dict(value)) if isinstance(value, Mapping) else copy.deepcopy(value)
                self.origins[here] = key_path(where) if isinstance(where, tuple) else where

    def _forget(self, prefix: KeyPath) -> None:
        for k in [k for k in self.origins if k[: len(prefix)] == prefix]:
            del self.origins[k]

    def origin(self, path: KeyPath) -> str:
        """The file key path that set ``path`` (longest recorded prefix, plus the rest)."""
        for cut in range(len(path), 0, -1):
            found = self.origins.get(path[:cut])
            if found is not None:
                rest = key_path(path[cut:])
                if not rest:
                    return found
                return f"{found}{rest}" if rest.startswith("[") else f"{found}.{rest}"
        return key_path(path)


def _normalize(entry: Mapping[str, Any]) -> dict[str, Any]:
    """Shorthands: ``observation = "prsa"`` → ``{kind = "prsa"}`` (also reward and algorithm)."""
    out = dict(entry)
    for key in STRATEGY_KEYS:
        if isinstance(out.get(key), str):
            out[key] = {"kind": out[key]}
    return out


def _nonfinite(value: Any, path: KeyPath = ()) -> Iterable[tuple[KeyPath, float]]:
    if isinstance(value, float) and not math.isfinite(value):
        yield path, value
    elif isinstance(value, Mapping):
        for k, v in value.items():
            yield from _nonfinite(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _nonfinite(v, (*path, i))


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"training.total_steps=1000"`` → ``(["training", "total_steps"], 1000)``; values are TOML."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise InputError(f"--set '{text}': expected KEY.PATH=VALUE, e.g. --set training.total_steps=1000")
    parts = key.split(".")
    if any(not re.fullmatch(r"[A-Za-z0-9_-]+", p) for p in parts):
        raise InputError(f"--set '{text}': '{key}' is not a dotted key path like training.total_steps")
    raw = raw.strip()
    try:
        value: Any = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word: a string (--set observation.kind=raw)
    return parts, value


def _nest(parts: Sequence[str], value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        out = {part: out}
    return out


# =========================================================================== resolution
def experiment_names(path: Path) -> list[str]:
    data = read_toml(path)
    exps = data.get("experiments")
    return list(exps) if isinstance(exps, dict) else []


def load_experiment(
    path: str | Path,
    name: str | None = None,
    *,
    overrides: Sequence[str] = (),
    seeds: Sequence[int] | None = None,
    configurations: Sequence[str] | None = None,
    check_files: bool = True,
) -> ExperimentSpec:
    """Read ``path``, resolve experiment ``name`` with ``overrides`` and validate it fully.

    ``seeds`` replaces the experiment's seeds and ``configurations`` keeps only the named
    configurations. Raises :class:`SpecError` (an ``InputError``, exit 2) listing every problem.
    """
    spec_path = Path(path)
    shown = str(path)
    data = read_toml(spec_path)
    problems: list[SpecProblem] = []

    def fail(key: str, message: str, value: Any = None, has_value: bool = False) -> SpecError:
        return SpecError(shown, [SpecProblem(shown, key, message, value, has_value)])

    for key in data:
        if key not in ("version", "defaults", "experiments"):
            raise fail(key, "unknown top-level key; allowed: version, defaults, experiments")
    version = data.get("version", SPEC_VERSION)
    if version != SPEC_VERSION:
        raise fail(
            "version", f"unsupported spec version; this prsa reads version {SPEC_VERSION}", version, True
        )
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise fail("defaults", "must be a table", defaults, True)
    experiments = data.get("experiments")
    if not isinstance(experiments, dict) or not experiments:
        raise fail("experiments", "no experiments declared; add a table experiments.NAME")
    for exp_name, entry in experiments.items():
        if not isinstance(entry, dict):
            raise fail(key_path(("experiments", exp_name)), "must be a table", entry, True)
    if name is None:
        if len(experiments) != 1:
            raise fail(
                "experiments",
                f"the file declares several experiments; choose one with --exp: {', '.join(experiments)}",
            )
        name = next(iter(experiments))
    if name not in experiments:
        raise fail(
            "experiments", f"no experiment named '{name}'; the file declares: {', '.join(experiments)}"
        )

    # the extends chain, base first
    chain: list[str] = []
    cursor: str | None = name
    while cursor is not None:
        if cursor in chain:
            raise fail(
                key_path(("experiments", cursor, "extends")),
                "circular 'extends'",
                " -> ".join([*chain, cursor]),
                True,
            )
        if cursor not in experiments:
            raise fail(
                key_path(("experiments", chain[-1], "extends")),
                "extends an experiment that does not exist",
                cursor,
                True,
            )
        chain.append(cursor)
        parent = experiments[cursor].get("extends")
        if parent is not None and not isinstance(parent, str):
            raise fail(
                key_path(("experiments", cursor, "extends")), "must be an experiment name", parent, True
            )
        cursor = parent
    chain.reverse()

    # experiment-level layers (config keys go to the configurations)
    exp_layers = _Layers()
    cfg_base = _Layers()
    conf_entries: list[tuple[dict[str, Any], KeyPath]] = []
    conf_list_origin = key_path(("experiments", name, "configurations"))
    exp_layers.add({"name": name}, "the experiment name")

    def split(entry: Mapping[str, Any], origin: KeyPath) -> None:
        norm = _normalize(entry)
        exp_part = {
            k: v for k, v in norm.items() if k not in CONFIG_KEYS and k not in ("extends", "configurations")
        }
        cfg_part = {k: v for k, v in norm.items() if k in CONFIG_KEYS}
        exp_layers.add(exp_part, origin)
        cfg_base.add(cfg_part, origin)

    split(defaults, ("defaults",))
    for link in chain:
        entry = experiments[link]
        split(entry, ("experiments", link))
        if "configurations" in entry:
            confs = entry["configurations"]
            if not isinstance(confs, list) or not all(isinstance(c, dict) for c in confs):
                raise fail(
                    key_path(("experiments", link, "configurations")),
                    "must be an array of tables ([[experiments.NAME.configurations]])",
                    confs,
                    True,
                )
            conf_entries = [(c, ("experiments", link, "configurations", i)) for i, c in enumerate(confs)]
            conf_list_origin = key_path(("experiments", link, "configurations"))
    if not conf_entries:
        conf_entries = [({"name": name}, ("experiments", name))]
    if configurations:
        known = [str(entry.get("name")) for entry, _ in conf_entries]
        unknown = [c for c in configurations if c not in known]
        if unknown:
            raise fail(
                key_path(("experiments", name, "configurations")),
                f"no configuration named {', '.join(unknown)}; this experiment has: {', '.join(known)}",
            )
        conf_entries = [(e, o) for e, o in conf_entries if e.get("name") in configurations]

    # --set overrides: experiment keys or configuration keys (applied to every configuration)
    set_layers: list[tuple[dict[str, Any], str, bool]] = []
    for text in overrides:
        parts, value = parse_override(text)
        if parts[0] in ("name", "extends", "configurations"):
            raise fail(f"--set {text}", f"'{parts[0]}' cannot be overridden; use --exp / --config to choose")
        layer = _normalize(_nest(parts, value))
        set_layers.append((layer, f"--set {text}", parts[0] in CONFIG_KEYS or parts[0] == "label"))
    for layer, origin, is_cfg in set_layers:
        if not is_cfg:
            exp_layers.add(layer, origin)

    configs_data: list[dict[str, Any]] = []
    config_layers: list[_Layers] = []
    for entry, conf_origin in conf_entries:
        layers = _Layers()
        layers.data = copy.deepcopy(cfg_base.data)
        layers.origins = dict(cfg_base.origins)
        layers.add(_normalize(entry), conf_origin)
        for layer, set_origin, is_cfg in set_layers:
            if is_cfg:
                layers.add(layer, set_origin)
        configs_data.append(layers.data)
        config_layers.append(layers)

    resolved = dict(exp_layers.data)
    if seeds is not None:
        resolved["seeds"] = list(seeds)
    resolved["configurations"] = configs_data

    def origin_of(path: KeyPath) -> str:
        if (
            len(path) >= 2
            and path[0] == "configurations"
            and isinstance(path[1], int)
            and path[1] < len(config_layers)
        ):
            return config_layers[path[1]].origin(path[2:])
        if path == ("configurations",):
            return conf_list_origin
        if path and path[0] == "seeds" and seeds is not None:
            return "--seed"
        return exp_layers.origin(path)

    for bad_path, bad in _nonfinite(resolved):
        problems.append(
            SpecProblem(
                shown, origin_of(bad_path), "must be a finite number (NaN and inf are not allowed)", bad, True
            )
        )
    if problems:
        raise SpecError(shown, problems, f"experiment '{name}'")

    try:
        spec = ExperimentSpec.model_validate(resolved, context={"base_dir": spec_path.resolve().parent})
    except ValidationError as exc:
        problems = [_problem(shown, err, resolved, origin_of) for err in exc.errors()]
        raise SpecError(shown, problems, f"experiment '{name}'") from None

    if check_files:
        problems = list(_check_worlds(spec, shown, origin_of))
        if problems:
            raise SpecError(shown, problems, f"experiment '{name}'")
    return spec


def _problem(file: str, err: Any, data: Any, origin_of: Any) -> SpecProblem:
    """Turn one pydantic error into a problem located in the file."""
    loc: list[str | int] = []
    node = data
    for part in err["loc"]:
        # a discriminated union inserts the tag (e.g. 'irsac') into loc: skip it
        if (
            isinstance(node, Mapping)
            and isinstance(part, str)
            and part not in node
            and node.get("kind") == part
        ):
            continue
        if loc and not isinstance(node, Mapping | list):
            break  # a shorthand string ("senv1", "denv0@0.2") was expanded: point at it
        loc.append(part)
        in_map = isinstance(node, Mapping) and part in node
        in_list = isinstance(node, list) and isinstance(part, int) and part < len(node)
        node = node[part] if in_map or in_list else None
    message = error_message(err)
    has_value = err["type"] != "missing" and "input" in err
    value = err.get("input")
    if err["type"] in ("union_tag_invalid", "union_tag_not_found") and isinstance(value, Mapping):
        value = value.get("kind")
        loc = [*loc, "kind"]
        has_value = err["type"] == "union_tag_invalid"
    nested = isinstance(value, Mapping) or (
        isinstance(value, list) and any(isinstance(v, Mapping) for v in value)
    )
    if nested and err["type"] != "extra_forbidden":
        has_value = False  # a whole table: the message says what is wrong with it
    return SpecProblem(file, origin_of(tuple(loc)), message, value, has_value)


def error_message(err: Any) -> str:
    """A pydantic error as one short sentence (friendlier for the common cases)."""
    kind = err["type"]
    ctx = err.get("ctx") or {}
    if kind == "union_tag_invalid":
        what = "strategy"
        loc = [p for p in err["loc"] if isinstance(p, str)]
        for section in ("observation", "reward", "algorithm", "world"):
            if section in loc:
                what = section
        expected = str(ctx.get("expected_tags", "")).replace("'", "")
        return f"unknown {what} '{ctx.get('tag')}'; choose one of {expected}"
    if kind == "union_tag_not_found":
        return "missing 'kind' (which strategy to use)"
    if kind == "extra_forbidden":
        return "unknown key (check the spelling; prsa schema lists every key)"
    if kind == "missing":
        return "required key is missing"
    msg = str(err["msg"])
    return msg.removeprefix("Value error, ")


def _check_worlds(spec: ExperimentSpec, file: str, origin_of: Any) -> Iterable[SpecProblem]:
    """Load every world the experiment uses, so a malformed world/map file fails now."""
    seen: dict[str, KeyPath] = {}
    for i, config in enumerate(spec.configurations):
        refs: list[tuple[KeyPath, str]] = [(("configurations", i, "env", "world"), config.env.world.ref)]
        refs += [
            (("configurations", i, "training", "eval_envs", j, "world"), s.world.ref)
            for j, s in enumerate(config.training.eval_envs)
        ]
        refs += [
            (("configurations", i, "evaluation", "envs", j, "world"), s.world.ref)
            for j, s in enumerate(config.evaluation.envs)
        ]
        for path, ref in refs:
            seen.setdefault(ref, path)
    for ref, path in seen.items():
        try:
            check_world(ref)
        except InputError as exc:
            yield SpecProblem(file, origin_of(path), exc.message, ref, True)


def load_run_spec(text: str, source: str = "spec.json") -> RunSpec:
    """A logged run spec (``spec.json`` artifact) back into a :class:`RunSpec`."""
    try:
        return RunSpec.model_validate_json(text)
    except ValidationError as exc:
        raise SpecError(
            source, [SpecProblem(source, key_path(e["loc"]), error_message(e)) for e in exc.errors()]
        ) from None


def spec_json_schema() -> dict[str, Any]:
    """JSON schema of a resolved experiment (what each ``experiments.NAME`` resolves to)."""
    schema = ExperimentSpec.model_json_schema()
    schema["title"] = "prsa experiment (resolved)"
    schema["description"] = (
        "One experiment of a prsa spec file after merging [defaults], the extends chain, the experiment's "
        "entry, each configuration's entry and --set overrides. The file itself is: version = 1, "
        "[defaults] (any experiment key or configuration key), [experiments.NAME] (experiment keys and "
        "configuration keys shared by its configurations, optional extends = 'OTHER'), and "
        "[[experiments.NAME.configurations]] (name, label and configuration keys)."
    )
    return schema
