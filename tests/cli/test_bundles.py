"""``prsa export`` / ``prsa import``: runs that travel between stores, and hostile bundles.

One tiny experiment is trained and evaluated once per module (``source``); every test
copies its store or its bundle. The table drawn after an import must equal the source's
byte for byte, and a refused bundle must leave the target store's files exactly as they
were (compared by hash).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from prsa_cli.cli.app import app
from prsa_cli.env import metrics as m
from prsa_cli.tracking import bundle_format as bf
from tests.cli.conftest import invoke as _invoke
from tests.cli.conftest import tiny_project

pytestmark = pytest.mark.timeout(600)


@dataclass(frozen=True)
class Source:
    runs: Path  # the source store's runs folder (do not write to it)
    spec: Path
    bundle: Path
    tables: Path  # prsa table tiny --out, from the source store


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Source]:
    folder = tmp_path_factory.mktemp("source")
    with tiny_project(folder) as spec:
        _invoke("train", str(spec), "--exp", "tiny")
        _invoke("eval", "--exp", "tiny")
        _invoke("table", "tiny", "--spec", str(spec), "--out", str(folder / "tables"))
        _invoke("export", "--exp", "tiny", str(folder / "tiny.zip"))
        yield Source(folder / "runs", spec, folder / "tiny.zip", folder / "tables")


def _store_files(runs: Path) -> dict[str, str]:
    if not runs.exists():
        return {}
    return {
        str(p.relative_to(runs)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(runs.rglob("*"))
        if p.is_file() and p.name != ".store.lock"
    }


def _rows(all_runs: bool = True) -> list[dict[str, object]]:
    args = ["runs", "--json"] + (["--all"] if all_runs else [])
    return list(json.loads(_invoke(*args)))


@pytest.mark.slow
# =========================================================================== round trips
def test_import_into_a_fresh_store_gives_the_same_table_and_no_duplicates(
    source: Source, store_dir: Path, tmp_path: Path
) -> None:
    out = _invoke("import", str(source.bundle), "--json")
    report = json.loads(out)["bundles"][0]
    assert report["imported"] == {"config": 2, "train": 4, "eval": 4} and report["already_there"] == 0
    _invoke("table", "tiny", "--spec", str(source.spec), "--out", str(tmp_path / "t"))
    for suffix in ("md", "csv", "tex"):
        assert (tmp_path / "t" / f"tiny.{suffix}").read_bytes() == (
            source.tables / f"tiny.{suffix}"
        ).read_bytes()

    # the cost comes from the runs' own start and end times, which travel with them
    imported_cost = json.loads(_invoke("cost", "--json"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PRSA_RUNS_DIR", str(source.runs))
        assert json.loads(_invoke("cost", "--json")) == imported_cost
    assert imported_cost["total"]["trained"] == 2 and imported_cost["total"]["evaluations"] == 4

    rows = _rows()
    again = json.loads(_invoke("import", str(source.bundle), "--json"))["bundles"][0]
    assert again["imported"] == {} and again["already_there"] == 10
    assert len(_rows()) == len(rows) == 10

    # ids are new; each run records its origin, and the links point at the new ids
    from mlflow.tracking import MlflowClient

    src = MlflowClient(tracking_uri=f"sqlite:///{source.runs / 'mlflow.db'}")
    dst = MlflowClient(tracking_uri=f"sqlite:///{store_dir / 'mlflow.db'}")
    id_map = report["id_map"]
    for old, new in id_map.items():
        a, b = src.get_run(old), dst.get_run(new)
        assert b.data.tags["prsa.bundle.origin_run"] == old
        assert (a.info.status, a.info.start_time, a.info.end_time) == (
            b.info.status,
            b.info.start_time,
            b.info.end_time,
        )
        assert a.data.params == b.data.params
        for key in ("mlflow.parentRunId", "prsa.source_run"):
            if key in a.data.tags:
                assert b.data.tags[key] == id_map[a.data.tags[key]]
        for key in a.data.metrics:
            hist = [(x.step, x.timestamp, x.value) for x in src.get_metric_history(old, key)]
            assert sorted(hist) == sorted(
                (x.step, x.timestamp, x.value) for x in dst.get_metric_history(new, key)
            )


@pytest.mark.slow
def test_an_imported_policy_evaluates_exactly_like_the_original(source: Source, store_dir: Path) -> None:
    report = json.loads(_invoke("import", str(source.bundle), "--json"))["bundles"][0]
    from mlflow.tracking import MlflowClient

    src = MlflowClient(tracking_uri=f"sqlite:///{source.runs / 'mlflow.db'}")
    dst = MlflowClient(tracking_uri=f"sqlite:///{store_dir / 'mlflow.db'}")
    train = next(
        old
        for old in report["id_map"]
        if src.get_run(old).data.tags.get("prsa.run_type") == "train"
        and src.get_run(old).data.tags.get("prsa.mode") == "trained"
    )
    new = report["id_map"][train]
    payload = torch.load(dst.download_artifacts(new, "model/final.pt"), weights_only=True)
    assert set(payload["agent"]) == {"actor"}  # the critics stayed behind
    _invoke("eval", "--run", new, "--envs", "train")
    evals = dst.search_runs(
        [dst.get_run(new).info.experiment_id],
        filter_string=f"tags.`prsa.source_run` = '{new}' and tags.`prsa.run_type` = 'eval'",
        order_by=["attributes.start_time DESC"],
    )
    fresh = m.read_records_json(Path(dst.download_artifacts(evals[0].info.run_id, "records/train.json")))
    originals = src.search_runs(
        [src.get_run(train).info.experiment_id],
        filter_string=f"tags.`prsa.source_run` = '{train}' and tags.`prsa.run_type` = 'eval'",
    )
    old = m.read_records_json(Path(src.download_artifacts(originals[0].info.run_id, "records/train.json")))
    assert fresh == old


def test_exporting_the_same_runs_twice_gives_the_same_bytes(
    source: Source, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PRSA_RUNS_DIR", str(source.runs))
    monkeypatch.chdir(tmp_path)
    _invoke("export", "--exp", "tiny", str(tmp_path / "again.zip"))
    assert (tmp_path / "again.zip").read_bytes() == source.bundle.read_bytes()
    _invoke("export", "--exp", "tiny", "--config", "apf", str(tmp_path))
    with zipfile.ZipFile(tmp_path / "tiny-apf.zip") as zf:
        manifest = json.loads(zf.read("manifest.json"))
    assert len(manifest["runs"]) == 1 + 2 + 2  # the parent, two seeds, their evaluations


def test_exporting_an_imported_bundle_gives_the_same_bytes(
    source: Source, store_dir: Path, tmp_path: Path
) -> None:
    # a fresh clone imports the committed bundles; exporting them again must change nothing
    _invoke("import", str(source.bundle))
    _invoke("export", "--exp", "tiny", str(tmp_path / "re-exported.zip"))
    assert (tmp_path / "re-exported.zip").read_bytes() == source.bundle.read_bytes()


@pytest.mark.slow
def test_newest_evals_leaves_the_superseded_evaluations_behind_and_keeps_the_table(
    source: Source, store_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    report = json.loads(_invoke("import", str(source.bundle), "--json"))["bundles"][0]
    rows = {r["run_id"]: r for r in _rows()}
    run = next(
        new
        for new in report["id_map"].values()
        if rows[new]["run_type"] == "train" and rows[new]["configuration"] == "irsac"
    )
    _invoke("eval", "--run", run, "--envs", "train,senv0")  # supersedes the imported evaluation
    _invoke("eval", "--run", run, "--envs", "train")  # newest for train only: the one before keeps senv0
    _invoke("table", "tiny", "--spec", str(source.spec), "--out", str(tmp_path / "here"))

    def evals_in(bundle: Path) -> int:
        with zipfile.ZipFile(bundle) as zf:
            manifest = json.loads(zf.read("manifest.json"))
            runs = [json.loads(zf.read(f"runs/{rid}/run.json")) for rid in manifest["runs"]]
        kinds = [run["tags"]["prsa.run_type"] for run in runs]
        return kinds.count("eval")

    _invoke("export", "--exp", "tiny", str(tmp_path / "all.zip"))
    _invoke("export", "--exp", "tiny", "--newest-evals", str(tmp_path / "newest.zip"))
    assert evals_in(tmp_path / "all.zip") == 4 + 2
    assert evals_in(tmp_path / "newest.zip") == 4 + 1  # the imported one of `run` stayed behind

    monkeypatch.setenv("PRSA_RUNS_DIR", str(tmp_path / "elsewhere"))
    _invoke("import", str(tmp_path / "newest.zip"))
    _invoke("table", "tiny", "--spec", str(source.spec), "--out", str(tmp_path / "there"))
    for suffix in ("md", "csv", "tex"):
        assert (tmp_path / "there" / f"tiny.{suffix}").read_bytes() == (
            tmp_path / "here" / f"tiny.{suffix}"
        ).read_bytes()


@pytest.mark.slow
def test_a_full_bundle_keeps_the_whole_agent_and_the_resumable_checkpoint(
    source: Source, store_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PRSA_RUNS_DIR", str(source.runs))
    _invoke("export", "--exp", "tiny", "--config", "irsac", "--full", str(tmp_path / "full.zip"))
    monkeypatch.setenv("PRSA_RUNS_DIR", str(store_dir))
    report = json.loads(_invoke("import", str(tmp_path / "full.zip"), "--json"))["bundles"][0]
    from prsa_cli.agents import checkpoint as ckpt

    trains = [
        (old, new)
        for old, new in report["id_map"].items()
        if (source.runs / "local" / old / "checkpoints").is_dir()
    ]
    assert len(trains) == 2
    for old, new in trains:
        original = ckpt.latest_checkpoint(source.runs / "local" / old / "checkpoints")
        copied = ckpt.latest_checkpoint(store_dir / "local" / new / "checkpoints")
        assert original is not None and copied is not None and original.name == copied.name
        _assert_same_tree(ckpt.load_checkpoint(original), ckpt.load_checkpoint(copied))


def _assert_same_tree(a: object, b: object) -> None:
    assert type(a) is type(b), (type(a), type(b))
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b)
        for key in a:
            _assert_same_tree(a[key], b[key])
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same_tree(x, y)
    elif isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b)
    else:
        assert a == b


def test_tensor_trees_round_trip_exactly() -> None:
    opt = torch.optim.Adam([torch.nn.Parameter(torch.ones(3))])
    opt.param_groups[0]["params"][0].grad = torch.ones(3)
    opt.step()
    tree = {
        "optimizer": opt.state_dict(),  # int keys and nested lists
        "python_rng": (3, tuple(range(5)), None),
        "gen": torch.Generator().manual_seed(3).get_state(),
        "arr": np.arange(6, dtype=np.int64).reshape(2, 3),
        "flags": [True, 1.5, float("nan"), "x", None],
        "__odd": {"__tensor__": 1},  # keys that look like markers survive too
    }
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.st"
        path.write_bytes(bf.tensor_file_bytes(tree))
        back = bf.read_tensor_file(path, "t.st")
    _assert_same_tree(tree, back)


@pytest.mark.slow
def test_import_into_a_real_mlflow_server_gives_the_same_table(
    source: Source, mlflow_server: str, store_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    _invoke("import", str(source.bundle))
    _invoke("table", "tiny", "--spec", str(source.spec), "--out", str(tmp_path / "t"))
    assert (tmp_path / "t" / "tiny.md").read_bytes() == (source.tables / "tiny.md").read_bytes()
    assert (tmp_path / "t" / "tiny.csv").read_bytes() == (source.tables / "tiny.csv").read_bytes()
    again = json.loads(_invoke("import", str(source.bundle), "--json"))["bundles"][0]
    assert again["imported"] == {}
    # and back out of the server: the exported runs import into an embedded store unchanged
    _invoke("export", "--exp", "tiny", str(tmp_path / "from-server.zip"))
    monkeypatch.delenv("MLFLOW_TRACKING_URI")
    _invoke("import", str(tmp_path / "from-server.zip"))
    _invoke("table", "tiny", "--spec", str(source.spec), "--out", str(tmp_path / "t2"))
    assert (tmp_path / "t2" / "tiny.md").read_bytes() == (source.tables / "tiny.md").read_bytes()
    assert not (store_dir / "local").exists() or not any((store_dir / "local").iterdir())


# =========================================================================== hostile bundles
def _members(bundle: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(bundle) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _rebuild(
    members: dict[str, bytes],
    out: Path,
    *,
    manifest_extra: dict[str, object] | None = None,
    relist: bool = True,
) -> Path:
    """Write ``members`` as a bundle, with a manifest whose member list matches them (``relist``)."""
    manifest = json.loads(members["manifest.json"])
    if relist:
        manifest["members"] = {
            name: {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
            for name, data in members.items()
            if name != "manifest.json"
        }
    manifest.update(manifest_extra or {})
    with zipfile.ZipFile(out, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, json.dumps(manifest).encode() if name == "manifest.json" else data)
    return out


def _with_symlink(bundle: Path, out: Path) -> Path:
    members = _members(bundle)
    members["runs/evil.json"] = b"/etc/passwd"
    _rebuild(members, out)
    with zipfile.ZipFile(out) as zf:
        infos = zf.infolist()
        data = {i.filename: zf.read(i) for i in infos}
    with zipfile.ZipFile(out, "w") as zf:
        for info in infos:
            if info.filename == "runs/evil.json":
                info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, data[info.filename])
    return out


def _hostile(case: str, bundle: Path, out: Path) -> Path:
    members = _members(bundle)
    some_run = next(n for n in members if n.endswith("/run.json"))
    if case == "not-a-zip":
        out.write_bytes(os.urandom(4096))
    elif case == "truncated":
        out.write_bytes(bundle.read_bytes()[: bundle.stat().st_size // 2])
    elif case == "wrong-version":
        _rebuild(members, out, manifest_extra={"version": 99})
    elif case == "zip-slip":
        members["../../escaped.json"] = b"{}"
        _rebuild(members, out)
    elif case == "absolute-path":
        members["/tmp/escaped.json"] = b"{}"
        _rebuild(members, out)
    elif case == "symlink":
        _with_symlink(bundle, out)
    elif case == "pickle":
        import pickle

        members[some_run.replace("run.json", "artifacts/model/evil.pt")] = pickle.dumps({"x": 1})
        _rebuild(members, out)
    elif case == "pickle-disguised-as-json":
        import pickle

        members[some_run] = pickle.dumps({"x": 1})
        _rebuild(members, out)
    elif case == "oversized":
        members[some_run.replace("run.json", "artifacts/big.txt")] = b"a" * 5_000_000
        _rebuild(members, out)
    elif case == "checksum":
        members[some_run] = members[some_run].replace(b"FINISHED", b"FAILED\x20\x20")
        _rebuild(members, out, relist=False)
    elif case == "bad-run-json":
        doc = json.loads(members[some_run])
        doc["status"] = "RUNNING"
        members[some_run] = json.dumps(doc).encode()
        _rebuild(members, out)
    elif case == "bad-tensor-file":
        name = next(n for n in members if n.endswith(".st"))
        members[name] = b"\x10\x00\x00\x00\x00\x00\x00\x00" + b"{not json at all"
        _rebuild(members, out)
    else:
        raise AssertionError(case)
    return out


HOSTILE = {  # case -> what the refusal must say
    "not-a-zip": "not a readable zip file",
    "truncated": "truncated or corrupt",
    "wrong-version": "bundle format version 99",
    "zip-slip": "'../../escaped.json' has an unsafe path",
    "absolute-path": "'/tmp/escaped.json' has an unsafe path",
    "symlink": "is a symbolic link",
    "pickle": "a pickle: bundles never hold pickles",
    "pickle-disguised-as-json": "is not UTF-8 text",
    "oversized": "over the limit of 4,000,000",
    "checksum": "does not match its checksum",
    "bad-run-json": "field 'status'",
    "bad-tensor-file": "the safetensors header is not JSON",
}


@pytest.fixture(scope="module")
def populated(source: Source, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A runs folder holding the imported tiny runs; tests copy it."""
    runs = tmp_path_factory.mktemp("populated") / "runs"
    mp = pytest.MonkeyPatch()
    mp.setenv("PRSA_RUNS_DIR", str(runs))
    mp.delenv("MLFLOW_TRACKING_URI", raising=False)
    try:
        _invoke("import", str(source.bundle))
        yield runs
    finally:
        mp.undo()


@pytest.mark.parametrize("case", HOSTILE)
def test_a_bad_bundle_exits_2_and_leaves_the_store_as_it_was(
    case: str,
    source: Source,
    populated: Path,
    store_dir: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(bf, "MAX_MEMBER_BYTES", 4_000_000)  # the oversized case, without writing gigabytes
    shutil.copytree(populated, store_dir)  # a store with runs in it: they must stay as they are
    before = _store_files(store_dir)
    assert before
    bad = _hostile(case, source.bundle, tmp_path / f"{case}.zip")
    # a good bundle first: it must not land either, since every bundle is checked before any write
    result = CliRunner().invoke(app, ["import", str(source.bundle), str(bad)])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    text = result.output.replace("\n", "")
    assert "refused whole" in text and str(bad) in text and HOSTILE[case] in text
    assert _store_files(store_dir) == before
    assert not (tmp_path / "escaped.json").exists() and not Path("/tmp/escaped.json").exists()


@pytest.mark.parametrize("case", ["zip-slip", "pickle"])
def test_a_bad_bundle_creates_no_store(case: str, source: Source, store_dir: Path, tmp_path: Path) -> None:
    bad = _hostile(case, source.bundle, tmp_path / f"{case}.zip")
    result = CliRunner().invoke(app, ["import", str(bad)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert HOSTILE[case] in result.output.replace("\n", "")
    assert not store_dir.exists()


def test_export_errors_are_clear(source: Source, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PRSA_RUNS_DIR", str(source.runs))
    runner = CliRunner()
    for args, expected in (
        (["export", "--exp", "nope", str(tmp_path / "x.zip")], "has no such experiment"),
        (
            ["export", "--exp", "tiny", "--config", "nope", str(tmp_path / "x.zip")],
            "no runs of that configuration",
        ),
        (["export", "--exp", "tiny", str(tmp_path / "x.tar")], "written as a .zip"),
        (["import", str(tmp_path / "missing.zip")], "no such file"),
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, (args, result.output)
        assert expected in result.output.replace("\n", " ") and "Traceback" not in result.output
    assert not (tmp_path / "x.zip").exists()


def test_trajectories_pack_to_the_same_bytes() -> None:
    doc = {
        "env": "senv1",
        "world": "senv1",
        "dynamic_speed": None,
        "episodes": [
            {
                "task_id": 0,
                "repeat": 0,
                "start": [0.1234567, 2.0, 3.1],
                "goal": [1.0, 2.0],
                "outcome": "lost",
                "note": None,
                "xy": [[0.713, 5.902], [-0.0, 0.0], [-5.187, -0.008], [30.0, -30.0]],
            },
            {
                "task_id": 1,
                "repeat": 0,
                "start": [0, 0, 0],
                "goal": [1, 1],
                "outcome": "success",
                "note": None,
                "xy": [],
            },
        ],
    }
    text = json.dumps(doc).encode()
    packed = bf.pack_trajectories(text)
    assert packed is not None and bf.unpack_trajectories(packed, "t") == text
    assert bf.pack_trajectories(b"{not json") is None
    assert (
        bf.pack_trajectories(json.dumps({**doc, "episodes": [{"xy": [[0.0001, 1.0]]}]}).encode()) is None
    )  # not mm
