"""Trained policies shipped with prsa: a catalog of named policy files, usable without any run.

The files live in ``prsa_cli/policies/shipped/`` (package data): one policy file per
policy (:mod:`prsa_cli.agents.policy_file`, weights only) and ``catalog.json``, which
says for each where it came from (experiment, configuration, seed, MLflow run and the
bundle that holds it), what it was trained with, and the success rate measured when it
was added (the fixed tasks of each env, task seed 0).

``prsa policies list`` shows the catalog; ``prsa eval --model NAME`` evaluates one;
``prsa policies add --run ID --name NAME`` (for maintainers) writes a new entry from a
finished training run of the store.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from prsa_cli.errors import InputError, NotFoundError

if TYPE_CHECKING:
    from rich.console import Console

    from prsa_cli.agents.policy_file import PolicyFile
    from prsa_cli.experiments.spec import RunSpec

PACKAGE_DIR = Path(__file__).resolve().parent / "shipped"
DIR_ENV = "PRSA_POLICIES_DIR"  # another catalog folder (tests, a lab's own policies)


def shipped_dir() -> Path:
    """The catalog folder: ``$PRSA_POLICIES_DIR`` if set, else the package's ``shipped/``."""
    raw = os.environ.get(DIR_ENV)
    return Path(raw).expanduser().resolve() if raw else PACKAGE_DIR


NAME_RE = r"^[a-z0-9][a-z0-9._-]{0,63}$"


@dataclass
class PolicyEntry:
    name: str
    file: str
    description: str
    experiment: str
    configuration: str
    seed: int
    source_run: str
    observation: str
    reward: str
    algorithm: str
    world: str
    total_steps: int
    measured_sr: dict[str, float] = field(default_factory=dict)  # env label -> SR (0..1)
    measured_with: str = ""

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


def catalog(path: Path | None = None) -> list[PolicyEntry]:
    path = path or shipped_dir() / "catalog.json"
    if not path.is_file():
        return []
    doc = json.loads(path.read_text(encoding="utf-8"))
    return [PolicyEntry(**entry) for entry in doc.get("policies", [])]


def resolve(name_or_file: str) -> PolicyFile:
    """A shipped policy by name, or a policy file by path; read weights-only and checked."""
    from prsa_cli.agents.policy_file import read_policy_file

    entries = {e.name: e for e in catalog()}
    if name_or_file in entries:
        return read_policy_file(shipped_dir() / entries[name_or_file].file)
    path = Path(name_or_file)
    if path.suffix or path.exists() or "/" in name_or_file:
        return read_policy_file(path)
    names = ", ".join(sorted(entries)) or "none yet"
    raise InputError(
        f"--model {name_or_file}: no shipped policy of that name (shipped: {names}) and no such file. "
        "Fix: pick a name from prsa policies list, or give the path of a .safetensors policy file."
    )


def add_policy(run_id: str, name: str, description: str, console: Console | None = None) -> PolicyEntry:
    """Write the final policy of training run ``run_id`` as shipped policy ``name``, measuring
    its SR on the fixed tasks of ``train`` and of its spec's evaluation envs."""
    import re

    from prsa_cli.fileio import atomic_write

    if not re.match(NAME_RE, name):
        raise InputError(f"--name {name}: use lower-case letters, digits, '.', '_' and '-' (at most 64).")
    folder = shipped_dir()
    file = f"{name}.safetensors"
    run_spec, origin = policy_file_of_run(run_id, folder / file)
    config = run_spec.configuration
    labels = ["train", *[s.label for s in config.evaluation.envs if s.label != "train"]]
    measured = {label: evaluate_sr(resolve(str(folder / file)), label, console) for label in labels}
    entry = PolicyEntry(
        name=name,
        file=file,
        description=description,
        experiment=run_spec.experiment,
        configuration=config.name,
        seed=run_spec.seed,
        source_run=origin,
        observation=config.observation.kind,
        reward=config.reward.kind,
        algorithm=config.algorithm.kind,
        world=config.env.world.ref,
        total_steps=config.training.total_steps,
        measured_sr=measured,
        measured_with=f"{config.evaluation.episodes} fixed tasks per env, each list run "
        f"{config.evaluation.repeats}x, task seed {config.evaluation.task_seed}, deterministic policy "
        "(prsa eval --model)",
    )
    entries = [e for e in catalog() if e.name != name] + [entry]
    doc = {"policies": [e.as_json() for e in sorted(entries, key=lambda e: e.name)]}
    atomic_write(folder / "catalog.json", json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return entry


def policy_file_of_run(run_id: str, path: Path) -> tuple[RunSpec, str]:
    """Write the final policy of training run ``run_id`` as a policy file at ``path``;
    returns the run's spec and its origin id (the id it had where it was trained)."""
    from prsa_cli.agents import checkpoint as ckpt
    from prsa_cli.agents.policy_file import write_policy_file
    from prsa_cli.experiments.spec import load_run_spec
    from prsa_cli.tracking import runs
    from prsa_cli.tracking.records import TrainRun
    from prsa_cli.tracking.store import Store
    from prsa_cli.tracking.tags import MODEL_ARTIFACT

    store = Store.open(create=False)
    run = runs.get_run(store, run_id)
    if not isinstance(run, TrainRun) or not run.complete:
        raise NotFoundError(
            f"run {run_id} is not a finished training run with a final policy (see prsa runs)."
        )
    model, spec_path = store.fetch_artifact(run, MODEL_ARTIFACT), store.fetch_artifact(run, "spec.json")
    if model is None or spec_path is None:
        raise NotFoundError(f"run {run_id} has no {MODEL_ARTIFACT} or spec.json artifact.")
    run_spec = load_run_spec(spec_path.read_text(encoding="utf-8"), f"run {run_id}: spec.json")
    from gymnasium import spaces

    from prsa_cli.evaluation.episodes import make_env

    env = make_env(run_spec.configuration, run_spec.configuration.env.world.ref)
    box = env.action_space
    assert isinstance(box, spaces.Box)
    origin = run.origin
    write_policy_file(
        path,
        ckpt.policy_only(ckpt.load_checkpoint(model)),
        run_spec=run_spec.model_dump(mode="json"),
        action_low=box.low.tolist(),
        action_high=box.high.tolist(),
        source_run=origin,
    )
    env.close()
    return run_spec, origin


def evaluate_sr(policy: PolicyFile, label: str, console: Console | None = None) -> float:
    """SR of ``policy`` on scenario ``label``'s fixed tasks (its spec's episodes and task seed)."""
    from prsa_cli.evaluation.policy_file import evaluate_policy_file

    result = evaluate_policy_file(policy, envs=label, console=console)
    return float(result.per_env[label]["SR"])
