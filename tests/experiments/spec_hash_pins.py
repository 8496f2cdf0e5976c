"""Print the spec hash of every run of every experiment in experiments.toml, as the pin test reads it.

    python -m tests.experiments.spec_hash_pins > tests/experiments/spec_hashes.json

Rerun it only when a change is *meant* to change what the runs train (a new default), and
say so in the commit: a changed hash means the trained runs no longer match the spec.
"""

from __future__ import annotations

import json
from pathlib import Path

from prsa_cli.experiments.spec import experiment_names, load_experiment

SPEC = Path(__file__).resolve().parents[2] / "experiments.toml"


def spec_hashes(path: Path = SPEC) -> dict[str, str]:
    """``"<experiment>/<configuration>/s<seed>"`` -> spec hash, for every run of the file."""
    out: dict[str, str] = {}
    for name in experiment_names(path):
        for run in load_experiment(path, name).runs():
            out[f"{name}/{run.configuration.name}/s{run.seed}"] = run.spec_hash
    return out


if __name__ == "__main__":
    print(json.dumps(spec_hashes(), indent=1, sort_keys=True))
