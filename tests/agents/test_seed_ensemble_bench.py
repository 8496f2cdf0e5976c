"""benchmarks/seed_ensemble.py's prototype computes S seeds' SAC updates as one ensemble: its
own check (the weights after a few ensembled updates against each seed's own ``SAC.update``)
must hold, or the timing it prints would compare different computations."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch

PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "seed_ensemble.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("seed_ensemble", PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["seed_ensemble"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(autouse=True)
def _seeded() -> None:
    """torch's global RNG initialises the agents' networks: seeded, the check is reproducible.
    Unseeded, its result ranged from 3e-8 to 1.4e-5 over seeds 0-5 (so the first test failed
    now and then): Adam's first steps divide each gradient by its own magnitude, so a
    rounding-level difference in a gradient near zero moves a weight by far more."""
    torch.manual_seed(0)


def test_the_ensembled_update_moves_each_seed_as_its_own_update(bench: ModuleType) -> None:
    assert bench.check_equivalence(2, updates=5) < 1e-6


def test_the_check_sees_a_wrong_ensemble(bench: ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    # the critics' pairing of seeds reversed: seed 0's critics train on seed 1's rows
    swapped = lambda self, x: x.flip(0).repeat_interleave(2, dim=0)  # noqa: E731
    monkeypatch.setattr(bench.SeedEnsembleSAC, "_pairs", swapped)
    assert bench.check_equivalence(2, updates=5) > 1e-4
