"""Shipped policies: ``prsa policies list/add``, ``prsa eval --model`` (same episodes as
``prsa eval --run``), ``--log``, and every refusal (unknown name, pickle, wrong size)."""

from __future__ import annotations

import json
import pickle
from collections.abc import Iterator
from pathlib import Path

import pytest

from prsa_cli.env import metrics as m
from tests.cli.conftest import invoke as _invoke
from tests.cli.conftest import tiny_project

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, str]]:
    """A store with the tiny experiment trained and evaluated; the seed-0 IRSAC run id."""
    folder = tmp_path_factory.mktemp("policies")
    with tiny_project(folder) as spec:
        _invoke("train", str(spec), "--exp", "tiny", "--config", "irsac", "--seed", "0")
        _invoke("eval", "--exp", "tiny", "--envs", "train,senv0")
        rows = json.loads(_invoke("runs", "--json"))
        yield folder / "runs", next(r["run_id"] for r in rows if r["configuration"] == "irsac")


@pytest.fixture
def catalog_dir(trained: tuple[Path, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PRSA_RUNS_DIR", str(trained[0]))
    monkeypatch.setenv("PRSA_POLICIES_DIR", str(tmp_path / "catalog"))
    return tmp_path / "catalog"


def _records(runs: Path, run_id: str, env: str) -> list[m.EpisodeRecord]:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{runs / 'mlflow.db'}")
    evals = client.search_runs(
        [client.get_run(run_id).info.experiment_id],
        filter_string=f"tags.`prsa.source_run` = '{run_id}' and tags.`prsa.run_type` = 'eval'",
    )
    return m.read_records_json(Path(client.download_artifacts(evals[0].info.run_id, f"records/{env}.json")))


@pytest.mark.slow
def test_add_list_and_evaluate_a_policy_like_its_run(
    trained: tuple[Path, str], catalog_dir: Path, tmp_path: Path
) -> None:
    runs, run_id = trained
    assert "no policy is shipped yet" in _invoke("policies", "list")
    _invoke("policies", "add", "--run", run_id, "--name", "tiny-s0", "--description", "a test policy")
    entries = json.loads(_invoke("policies", "list", "--json"))
    assert [e["name"] for e in entries] == ["tiny-s0"]
    entry = entries[0]
    assert (entry["experiment"], entry["configuration"], entry["seed"], entry["source_run"]) == (
        "tiny",
        "irsac",
        0,
        run_id,
    )
    assert (entry["observation"], entry["algorithm"], entry["total_steps"]) == ("prsa", "irsac", 300)
    for env in ("train", "senv0"):  # the measured SR is what the run's own evaluation found
        records = _records(runs, run_id, env)
        assert entry["measured_sr"][env] == pytest.approx(m.success_rate(records))
    assert "tiny-s0" in _invoke("policies", "list")

    out = tmp_path / "eval"
    _invoke("eval", "--model", "tiny-s0", "--envs", "train,senv0", "--out", str(out))
    for env in ("train", "senv0"):  # episode for episode the same as prsa eval --run
        assert m.read_records_json(out / "records" / f"{env}.json") == _records(runs, run_id, env)
    assert (out / "trajectories" / "train.json").is_file() and (out / "figures" / "train.png").is_file()
    by_path = tmp_path / "copy.safetensors"
    by_path.write_bytes((catalog_dir / "tiny-s0.safetensors").read_bytes())
    _invoke("eval", "--model", str(by_path), "--envs", "train", "--out", str(tmp_path / "eval2"))
    assert (tmp_path / "eval2" / "records" / "train.json").read_bytes() == (
        out / "records" / "train.json"
    ).read_bytes()


def test_a_logged_evaluation_is_a_run_like_any_other(trained: tuple[Path, str], catalog_dir: Path) -> None:
    _invoke("policies", "add", "--run", trained[1], "--name", "tiny-s0")
    first = _invoke("eval", "--model", "tiny-s0", "--envs", "train", "--log")
    second = _invoke("eval", "--model", "tiny-s0", "--envs", "train", "--log")
    assert "workflowType=machine_learning" in first
    rows = json.loads(_invoke("runs", "--json", "--all", "--exp", "policies"))
    assert len([r for r in rows if r["run_type"] == "train"]) == 1  # one run per policy file
    assert len([r for r in rows if r["run_type"] == "eval"]) == 2
    assert "SR" in _invoke("table", "policies") and first != second


def test_refusals_exit_2_with_a_clear_message(
    catalog_dir: Path, tmp_path: Path, trained: tuple[Path, str]
) -> None:
    crafted = tmp_path / "evil.safetensors"
    crafted.write_bytes(pickle.dumps({"x": 1}))
    torch_file = tmp_path / "model.pt"
    import torch

    torch.save({"a": torch.zeros(2)}, torch_file)
    not_ours = tmp_path / "other.safetensors"
    import numpy as np
    from safetensors.numpy import save

    not_ours.write_bytes(save({"w": np.zeros(2, dtype=np.float32)}))
    _invoke("policies", "add", "--run", trained[1], "--name", "tiny-s0")
    wrong = _with_dims(catalog_dir / "tiny-s0.safetensors", tmp_path / "wrong.safetensors")
    for model, expected in (
        ("no-such-policy", "no shipped policy of that name"),
        (str(crafted), "it is a pickle or a torch checkpoint"),
        (str(torch_file), "it is a pickle or a torch checkpoint"),
        (str(not_ours), "it is not a prsa policy"),
        (str(wrong), "it expects observations of 99 values"),
        (str(tmp_path / "missing.safetensors"), "no such file"),
    ):
        out = _invoke("eval", "--model", model, "--envs", "train", code=2)
        assert expected in out.replace("\n", " "), (model, out)


def _with_dims(source: Path, target: Path) -> Path:
    """The same policy with its recorded observation size changed (as if built for another LiDAR)."""
    from safetensors import safe_open
    from safetensors.numpy import load, save

    with safe_open(str(source), framework="numpy") as handle:
        meta = handle.metadata()
    doc = json.loads(meta["prsa_policy"])
    doc["dims"][0] = 99
    target.write_bytes(save(load(source.read_bytes()), metadata={"prsa_policy": json.dumps(doc)}))
    return target


@pytest.mark.slow
def test_the_shipped_policies_reload_with_their_measured_success_rate() -> None:
    """Every policy of prsa_cli/policies/shipped scores on `train` what its catalog says."""
    from prsa_cli.evaluation.policy_file import evaluate_policy_file
    from prsa_cli.policies import PACKAGE_DIR, catalog, resolve

    entries = catalog(PACKAGE_DIR / "catalog.json")
    assert entries, "no shipped policy"
    for entry in entries:
        assert (PACKAGE_DIR / entry.file).is_file()
        result = evaluate_policy_file(resolve(str(PACKAGE_DIR / entry.file)), envs="train")
        assert result.per_env["train"]["SR"] == pytest.approx(entry.measured_sr["train"], abs=1e-9)
