"""Reading a spec file and resolving one experiment of it into a validated
:class:`~prsa_cli.experiments.spec.models.ExperimentSpec`.

:func:`load_experiment` is a sequence of named steps: top-level checks, the choice of
the experiment, its ``extends`` chain, the layers (``[defaults]``, the chain, the
experiment, each configuration), the ``--set`` overrides, the NaN/inf scan, pydantic
validation, and loading every world file it names. Each step raises a
:class:`~prsa_cli.experiments.spec.problems.SpecError` that names the file and the key
path where the offending value was written.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from prsa_cli.errors import InputError
from prsa_cli.experiments.components import check_world
from prsa_cli.experiments.spec.layers import Layers, nest, nonfinite, normalize, parse_override
from prsa_cli.experiments.spec.models import (
    CONFIG_KEYS,
    SPEC_VERSION,
    ExperimentSpec,
    KeyPath,
    RunSpec,
)
from prsa_cli.experiments.spec.problems import (
    SpecError,
    SpecProblem,
    error_message,
    key_path,
    problem_from_pydantic,
)

OriginOf = Callable[[KeyPath], str]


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


def experiment_names(path: Path) -> list[str]:
    data = read_toml(path)
    exps = data.get("experiments")
    return list(exps) if isinstance(exps, dict) else []


def _fail(file: str, key: str, message: str, value: Any = None, has_value: bool = False) -> SpecError:
    return SpecError(file, [SpecProblem(file, key, message, value, has_value)])


# =========================================================================== resolution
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
    spec_path, shown = Path(path), str(path)
    defaults, experiments = _top_level(read_toml(spec_path), shown)
    name = _choose_experiment(experiments, name, shown)
    chain = _extends_chain(experiments, name, shown)
    layers = _Resolution.from_chain(defaults, experiments, chain, name, shown)
    layers.keep_configurations(configurations)
    layers.apply_overrides(overrides)
    resolved = layers.resolved(seeds)
    origin_of = layers.origin_finder(seeds is not None)
    context = f"experiment '{name}'"
    _reject_nonfinite(resolved, origin_of, shown, context)
    spec = _validate(resolved, origin_of, spec_path, shown, context)
    spec._positions = layers.positions()
    problems = list(_check_policy_sources(spec, spec_path, shown, origin_of))
    if check_files:
        problems += list(_check_worlds(spec, shown, origin_of))
    if problems:
        raise SpecError(shown, problems, context)
    return spec


def _check_policy_sources(
    spec: ExperimentSpec, spec_path: Path, shown: str, origin_of: OriginOf
) -> Iterable[SpecProblem]:
    """Each ``policy_from`` names a trained configuration of this file with the same training."""
    for i, config in enumerate(spec.configurations):
        if config.policy_from is None:
            continue
        key = origin_of(("configurations", i, "policy_from"))
        exp_name, config_name = config.policy_from.split("/")
        try:
            source_spec = load_experiment(
                spec_path, exp_name, configurations=[config_name], check_files=False
            )
        except SpecError as exc:
            yield SpecProblem(
                shown, key, f"cannot use {config.policy_from}: {exc.problems[0]}", config.policy_from, True
            )
            continue
        source = source_spec.configurations[0]
        why = None
        if source_spec.tracking_name != exp_name:
            why = f"its runs are kept in experiment '{source_spec.tracking_name}'; name that one"
        elif source.policy_from is not None or source.evaluation_only:
            why = "it is not trained itself (a planner, or it takes its policy from elsewhere too)"
        elif missing := sorted(set(spec.seeds) - set(source_spec.seeds)):
            why = f"it has no seed(s) {missing}"
        else:
            mine, theirs = config.training_identity(), source.training_identity()
            differ = [k for k in mine if mine[k] != theirs[k]]
            if differ:
                why = (
                    f"it trains with other {', '.join(differ)}; only the same training's policy can be reused"
                )
        if why:
            yield SpecProblem(
                shown, key, f"cannot take the policy of {config.policy_from}: {why}", config.policy_from, True
            )


def _top_level(data: Mapping[str, Any], shown: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(``[defaults]``, ``[experiments]``) after checking the file's top-level keys and version."""
    for key in data:
        if key not in ("version", "defaults", "experiments"):
            raise _fail(shown, key, "unknown top-level key; allowed: version, defaults, experiments")
    version = data.get("version", SPEC_VERSION)
    if version != SPEC_VERSION:
        raise _fail(
            shown,
            "version",
            f"unsupported spec version; this prsa reads version {SPEC_VERSION}",
            version,
            True,
        )
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise _fail(shown, "defaults", "must be a table", defaults, True)
    experiments = data.get("experiments")
    if not isinstance(experiments, dict) or not experiments:
        raise _fail(shown, "experiments", "no experiments declared; add a table experiments.NAME")
    for exp_name, entry in experiments.items():
        if not isinstance(entry, dict):
            raise _fail(shown, key_path(("experiments", exp_name)), "must be a table", entry, True)
    return defaults, experiments


def _choose_experiment(experiments: Mapping[str, Any], name: str | None, shown: str) -> str:
    if name is None:
        if len(experiments) != 1:
            raise _fail(
                shown,
                "experiments",
                f"the file declares several experiments; choose one with --exp: {', '.join(experiments)}",
            )
        return next(iter(experiments))
    if name not in experiments:
        raise _fail(
            shown, "experiments", f"no experiment named '{name}'; the file declares: {', '.join(experiments)}"
        )
    return name


def _extends_chain(experiments: Mapping[str, Any], name: str, shown: str) -> list[str]:
    """The experiment and the ones it extends, base first; refuses cycles and unknown bases."""
    chain: list[str] = []
    cursor: str | None = name
    while cursor is not None:
        if cursor in chain:
            where = key_path(("experiments", cursor, "extends"))
            raise _fail(shown, where, "circular 'extends'", " -> ".join([*chain, cursor]), True)
        if cursor not in experiments:
            where = key_path(("experiments", chain[-1], "extends"))
            raise _fail(shown, where, "extends an experiment that does not exist", cursor, True)
        chain.append(cursor)
        parent = experiments[cursor].get("extends")
        if parent is not None and not isinstance(parent, str):
            where = key_path(("experiments", cursor, "extends"))
            raise _fail(shown, where, "must be an experiment name", parent, True)
        cursor = parent
    return list(reversed(chain))


@dataclass
class _Resolution:
    """The layers of one experiment: its own keys, the configuration keys every configuration
    inherits, the configurations' entries and the ``--set`` overrides meant for them."""

    name: str
    shown: str
    experiment: Layers = field(default_factory=Layers)
    configuration_base: Layers = field(default_factory=Layers)
    entries: list[tuple[dict[str, Any], KeyPath]] = field(default_factory=list)
    entries_origin: str = ""
    configuration_overrides: list[tuple[dict[str, Any], str]] = field(default_factory=list)
    configuration_layers: list[Layers] = field(default_factory=list)

    @classmethod
    def from_chain(
        cls,
        defaults: Mapping[str, Any],
        experiments: Mapping[str, Any],
        chain: list[str],
        name: str,
        shown: str,
    ) -> _Resolution:
        r = cls(name, shown, entries_origin=key_path(("experiments", name, "configurations")))
        r.experiment.add({"name": name}, "the experiment name")
        r._split(defaults, ("defaults",))
        for link in chain:
            entry = experiments[link]
            r._split(entry, ("experiments", link))
            if "configurations" in entry:
                confs = entry["configurations"]
                where = ("experiments", link, "configurations")
                if not isinstance(confs, list) or not all(isinstance(c, dict) for c in confs):
                    raise _fail(
                        shown,
                        key_path(where),
                        "must be an array of tables ([[experiments.NAME.configurations]])",
                        confs,
                        True,
                    )
                r.entries = [(c, (*where, i)) for i, c in enumerate(confs)]
                r.entries_origin = key_path(where)
        if not r.entries:
            r.entries = [({"name": name}, ("experiments", name))]
        return r

    def _split(self, entry: Mapping[str, Any], origin: KeyPath) -> None:
        """Experiment keys to the experiment, configuration keys to every configuration."""
        norm = normalize(entry)
        exp_part = {k: v for k, v in norm.items() if k not in (*CONFIG_KEYS, "extends", "configurations")}
        self.experiment.add(exp_part, origin)
        self.configuration_base.add({k: v for k, v in norm.items() if k in CONFIG_KEYS}, origin)

    def positions(self) -> dict[str, int]:
        """Each kept configuration's index in the array of tables that declared it."""
        return {
            str(entry.get("name")): int(origin[-1]) if isinstance(origin[-1], int) else 0
            for entry, origin in self.entries
        }

    def keep_configurations(self, names: Sequence[str] | None) -> None:
        if not names:
            return
        known = [str(entry.get("name")) for entry, _ in self.entries]
        unknown = [c for c in names if c not in known]
        if unknown:
            raise _fail(
                self.shown,
                key_path(("experiments", self.name, "configurations")),
                f"no configuration named {', '.join(unknown)}; this experiment has: {', '.join(known)}",
            )
        self.entries = [(e, o) for e, o in self.entries if e.get("name") in names]

    def apply_overrides(self, overrides: Sequence[str]) -> None:
        """``--set`` of an experiment key applies to it; of a configuration key, to every configuration."""
        for text in overrides:
            parts, value = parse_override(text)
            if parts[0] in ("name", "extends", "configurations"):
                raise _fail(
                    self.shown,
                    f"--set {text}",
                    f"'{parts[0]}' cannot be overridden; use --exp / --config to choose",
                )
            layer = normalize(nest(parts, value))
            if parts[0] in CONFIG_KEYS or parts[0] == "label":
                self.configuration_overrides.append((layer, f"--set {text}"))
            else:
                self.experiment.add(layer, f"--set {text}")

    def resolved(self, seeds: Sequence[int] | None) -> dict[str, Any]:
        """The merged experiment, each configuration = base ← its entry ← the overrides."""
        self.configuration_layers = []
        for entry, origin in self.entries:
            layers = Layers()
            layers.data = copy.deepcopy(self.configuration_base.data)
            layers.origins = dict(self.configuration_base.origins)
            layers.add(normalize(entry), origin)
            for layer, set_origin in self.configuration_overrides:
                layers.add(layer, set_origin)
            self.configuration_layers.append(layers)
        resolved = dict(self.experiment.data)
        if seeds is not None:
            resolved["seeds"] = list(seeds)
        resolved["configurations"] = [layers.data for layers in self.configuration_layers]
        return resolved

    def origin_finder(self, seeds_given: bool) -> OriginOf:
        """Where in the file (or the command line) the value at a resolved key path was written."""
        config_layers = self.configuration_layers

        def origin_of(path: KeyPath) -> str:
            in_config = len(path) >= 2 and path[0] == "configurations" and isinstance(path[1], int)
            if in_config and int(path[1]) < len(config_layers):
                return config_layers[int(path[1])].origin(path[2:])
            if path == ("configurations",):
                return self.entries_origin
            if path and path[0] == "seeds" and seeds_given:
                return "--seed"
            return self.experiment.origin(path)

        return origin_of


def _reject_nonfinite(resolved: Mapping[str, Any], origin_of: OriginOf, shown: str, context: str) -> None:
    problems = [
        SpecProblem(
            shown, origin_of(path), "must be a finite number (NaN and inf are not allowed)", bad, True
        )
        for path, bad in nonfinite(resolved)
    ]
    if problems:
        raise SpecError(shown, problems, context)


def _validate(
    resolved: Mapping[str, Any], origin_of: OriginOf, spec_path: Path, shown: str, context: str
) -> ExperimentSpec:
    try:
        return ExperimentSpec.model_validate(resolved, context={"base_dir": spec_path.resolve().parent})
    except ValidationError as exc:
        problems = [problem_from_pydantic(shown, err, resolved, origin_of) for err in exc.errors()]
        raise SpecError(shown, problems, context) from None


def _check_worlds(spec: ExperimentSpec, file: str, origin_of: OriginOf) -> Iterable[SpecProblem]:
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
    broken: set[str] = set()
    for ref, path in seen.items():
        try:
            check_world(ref)
        except InputError as exc:
            broken.add(ref)
            yield SpecProblem(file, origin_of(path), exc.message, ref, True)
    yield from _check_missions(spec, file, origin_of, broken)


def _check_missions(
    spec: ExperimentSpec, file: str, origin_of: OriginOf, broken: set[str]
) -> Iterable[SpecProblem]:
    """Every mission waypoint inside its map and clear of obstacles (checked once per route)."""
    from prsa_cli.evaluation.legs import check_waypoints
    from prsa_cli.simulator.catalog import load_world

    checked: set[tuple[str, tuple[tuple[float, float], ...]]] = set()
    for i, config in enumerate(spec.configurations):
        for j, scenario in enumerate(config.evaluation.envs):
            if scenario.waypoints is None or scenario.world.ref in broken:
                continue
            key = (scenario.world.ref, tuple(scenario.waypoints))
            if key in checked:
                continue
            checked.add(key)
            try:
                where = f"the waypoints of scenario '{scenario.label}' on {scenario.world.ref}"
                check_waypoints(load_world(scenario.world.ref), scenario.waypoints, where)
            except InputError as exc:
                path = ("configurations", i, "evaluation", "envs", j, "waypoints")
                yield SpecProblem(file, origin_of(path), exc.message, str(scenario.waypoints), True)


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
