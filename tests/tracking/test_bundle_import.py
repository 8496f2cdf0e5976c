"""``prsa import`` refuses every malformed bundle with exit 2 and leaves the store byte-identical.

One test per way a seeded fuzz of a committed bundle once broke the import (issue 32):
each builds the bad bundle from ``small_bundle``, imports it into a store that already
holds a run, and checks the exit code, that the message names the member or field, and
that every file of the store (the SQLite database included) is as it was.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from prsa_cli.tracking import bundle_format as bf
from tests.tracking.conftest import (
    CONFIG_RUN,
    EVAL_RUN,
    MODEL,
    TRAIN_RUN,
    Members,
    dumps_raw,
    join_safetensors,
    nested,
    patch_flags,
    put_run_doc,
    read_members,
    run_doc,
    run_import,
    split_safetensors,
    store_state,
    write_bundle,
)

TENSOR_MEMBER = bf.run_member(TRAIN_RUN, "tensors", MODEL + bf.TENSOR_SUFFIX)
PACKED_MEMBER = bf.run_member(EVAL_RUN, "packed", "trajectories/RE1.json" + bf.TENSOR_SUFFIX)
METRICS_MEMBER = bf.run_member(EVAL_RUN, "metrics.json")


def _set_run(
    run_id: str, key: str, value: object, raw: dict[str, str] | None = None
) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        doc = run_doc(members, run_id)
        doc[key] = value
        put_run_doc(members, run_id, doc, raw)

    return mutate


def _set_tag(run_id: str, key: str, value: str) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        doc = run_doc(members, run_id)
        doc["tags"][key] = value
        put_run_doc(members, run_id, doc)

    return mutate


def _metric_step(literal: str) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        doc = json.loads(members[METRICS_MEMBER])
        key = sorted(doc)[0]
        doc[key]["step"][0] = "@RAW@"
        members[METRICS_MEMBER] = dumps_raw(doc, {"@RAW@": literal})

    return mutate


def _tensor_header(dtype: str, shape: list[int]) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        header, body = split_safetensors(members[TENSOR_MEMBER])
        name = next(k for k in header if k != "__metadata__" and header[k]["dtype"] == "F32")
        header[name]["dtype"], header[name]["shape"] = dtype, shape  # the same byte count
        members[TENSOR_MEMBER] = join_safetensors(header, body)

    return mutate


def _tensor_skeleton(skeleton: object) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        header, body = split_safetensors(members[TENSOR_MEMBER])
        header["__metadata__"][bf.TREE_METADATA_KEY] = json.dumps(skeleton)
        members[TENSOR_MEMBER] = join_safetensors(header, body)

    return mutate


def _packed_episodes(episodes: object) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        header, body = split_safetensors(members[PACKED_MEMBER])
        doc = json.loads(header["__metadata__"][bf.TREE_METADATA_KEY])
        doc["episodes"] = episodes
        header["__metadata__"][bf.TREE_METADATA_KEY] = json.dumps(doc)
        members[PACKED_MEMBER] = join_safetensors(header, body)

    return mutate


def _add_artifact(rel: str, data: bytes = b"x\n") -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        members[bf.run_member(TRAIN_RUN, "artifacts", rel)] = data
        doc = run_doc(members, TRAIN_RUN)
        doc["artifacts"] = [*doc["artifacts"], rel]
        put_run_doc(members, TRAIN_RUN, doc)

    return mutate


def _artifact_json(text: str) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        members[bf.run_member(EVAL_RUN, "artifacts", "records/RE1.json")] = text.encode()

    return mutate


def _metric_key(key: str) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        doc = json.loads(members[METRICS_MEMBER])
        doc[key] = doc.pop(sorted(doc)[0])
        members[METRICS_MEMBER] = json.dumps(doc).encode()

    return mutate


def _param_key(key: str) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        doc = run_doc(members, EVAL_RUN)
        doc["params"][key] = "1"
        put_run_doc(members, EVAL_RUN, doc)

    return mutate


def _experiment(name: str) -> Callable[[Members], None]:
    def mutate(members: Members) -> None:
        for run_id in (CONFIG_RUN, TRAIN_RUN, EVAL_RUN):
            doc = run_doc(members, run_id)
            doc["experiment"] = name
            put_run_doc(members, run_id, doc)

    return mutate


# case -> (what to do to the bundle, what the message must say)
CASES: dict[str, tuple[Callable[[Members], None], str]] = {
    "json-depth-5000-in-run-json": (
        _set_run(EVAL_RUN, "params", "@RAW@", {"@RAW@": nested(5000)}),
        f"member '{bf.run_member(EVAL_RUN, 'run.json')}' is nested deeper than 64 levels",
    ),
    "json-depth-200-in-an-artifact": (
        _artifact_json(nested(200)),
        "'runs/e22031a19efe429c86595e110b1b78df/artifacts/records/RE1.json' is nested deeper than 64",
    ),
    "int-of-5000-digits": (_metric_step("9" * 5000), "holds an integer of 5,000 digits"),
    "int-beyond-64-bits-as-step": (_metric_step(str(2**63)), "step[0] is 9223372036854775808, not a 64-bit"),
    "int-beyond-64-bits-as-start-time": (_set_run(TRAIN_RUN, "start_time", 2**63), "field 'start_time'"),
    "inf-as-step": (_metric_step("Infinity"), "step[0] is inf, not a 64-bit integer"),
    "1e400-as-step": (_metric_step("1e400"), "step[0] is inf, not a 64-bit integer"),
    "float-as-step": (_metric_step("1.5"), "step[0] is 1.5, not a 64-bit integer"),
    "nan-as-metric-value": (
        lambda m: _metric_value_nan(m),
        "value[0] is nan, not a finite number",
    ),
    "dtype-bf16": (_tensor_header("BF16", [2, 4]), "has dtype 'BF16', which prsa cannot load"),
    "dtype-f8-e5m2": (_tensor_header("F8_E5M2", [4, 4]), "has dtype 'F8_E5M2', which prsa cannot load"),
    "packed-episodes-not-a-list": (_packed_episodes(5), "no list of episode objects"),
    "packed-episode-not-an-object": (_packed_episodes(["x"]), "no list of episode objects"),
    "tensor-tree-tuple-of-an-int": (_tensor_skeleton({"__tuple__": 5}), "malformed __tuple__ entry"),
    "tensor-tree-items-with-a-list-key": (
        _tensor_skeleton({"__items__": [[[1], 2]]}),
        "malformed __items__ entry in the skeleton at the root[0]",
    ),
    "tensor-tree-names-a-missing-tensor": (
        _tensor_skeleton({"w": {"__tensor__": "nope"}}),
        "names a tensor 'nope' that the file does not hold",
    ),
    "run-json-tags-of-the-wrong-type": (_set_run(TRAIN_RUN, "tags", ["a"]), "field 'tags'"),
    "run-json-param-value-a-number": (_set_run(TRAIN_RUN, "params", {"lr": 1}), "field 'params.lr'"),
    "path-component-of-300-characters": (
        _add_artifact("a" * 296 + ".txt"),
        "a path component of 300 characters",
    ),
    "member-both-file-and-folder": (
        lambda m: _add_artifact("spec.json/inner.json", b"{}")(m),
        "'runs/7e6c079c210b45c186060e29e9e5762c/artifacts/spec.json' is a file and also the folder of",
    ),
    "members-differ-only-in-case": (_add_artifact("SPEC.json", b"{}"), "differ only in case"),
    "own-parent": (
        _set_tag(TRAIN_RUN, "mlflow.parentRunId", TRAIN_RUN),
        "points (mlflow.parentRunId) at itself",
    ),
    "parent-cycle": (_set_tag(CONFIG_RUN, "mlflow.parentRunId", EVAL_RUN), "link to each other in a cycle"),
    "parent-outside-the-bundle": (
        _set_tag(TRAIN_RUN, "mlflow.parentRunId", "f" * 32),
        f"points (mlflow.parentRunId) at run {'f' * 32}, which the bundle does not hold",
    ),
    "metric-key-mlflow-refuses": (
        _metric_key("bad!key"),
        "the metric key 'bad!key' holds a character MLflow",
    ),
    "metric-key-a-path-up": (_metric_key("../up"), "the metric key '../up' is a path MLflow refuses"),
    "param-key-mlflow-refuses": (_param_key("it's"), "field 'params': the key \"it's\" holds a character"),
    "tag-key-of-300-characters": (
        _set_tag(EVAL_RUN, "k" * 300, "v"),
        "is 300 characters long, over MLflow's",
    ),
    "tag-value-over-mlflow-limit": (_set_tag(EVAL_RUN, "note", "v" * 8001), "over MLflow's limit of 8,000"),
    "config-hash-with-both-quotes": (
        _set_tag(CONFIG_RUN, "prsa.config_hash", "a'b\"c"),
        "field 'tags.prsa.config_hash': the value holds both quote characters",
    ),
    "origin-with-a-quote": (_set_tag(EVAL_RUN, "prsa.bundle.origin_run", "x' or '1'='1"), "is not a run id"),
    "experiment-name-of-500-characters": (_experiment("e" * 500), "is 500 characters long (the limit is 64)"),
    "experiment-name-blank": (_experiment(" "), "the experiment name ' ' is empty or blank"),
    "experiment-name-with-a-slash": (_experiment("a/b"), "must start with a letter or digit"),
}


def _metric_value_nan(members: Members) -> None:
    doc = json.loads(members[METRICS_MEMBER])
    doc[sorted(doc)[0]]["value"][0] = float("nan")
    members[METRICS_MEMBER] = json.dumps(doc).encode()


def _assert_refused(bad: Path, runs: Path, before: dict[str, str], expected: str) -> None:
    code, output, exc = run_import(bad)
    assert exc is None, repr(exc)
    assert code == 2, output
    assert "Traceback" not in output
    text = " ".join(output.split())
    assert str(bad) in text and "refused whole" in text, text
    assert expected in text, text
    assert store_state(runs) == before


@pytest.mark.parametrize("case", CASES)
def test_a_malformed_bundle_exits_2_naming_the_field_and_leaves_the_store_as_it_was(
    case: str, small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    mutate, expected = CASES[case]
    members = read_members(small_bundle)
    mutate(members)
    bad = write_bundle(members, tmp_path / f"{case}.zip")
    runs = fresh_store(tmp_path / "runs")
    _assert_refused(bad, runs, store_state(runs), expected)


def test_zip_flag_bit_5_is_refused(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    bad = write_bundle(read_members(small_bundle), tmp_path / "flag5.zip")
    patch_flags(bad, bf.run_member(EVAL_RUN, "artifacts", "summary.md"), 0x20)  # "compressed patched data"
    runs = fresh_store(tmp_path / "runs")
    _assert_refused(bad, runs, store_state(runs), "carries zip flags 0x0020")


def test_a_good_bundle_before_a_bad_one_is_not_imported_either(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    members = read_members(small_bundle)
    CASES["own-parent"][0](members)
    bad = write_bundle(members, tmp_path / "bad.zip")
    runs = fresh_store(tmp_path / "runs")
    before = store_state(runs)
    code, output, _ = run_import(small_bundle, bad)
    assert code == 2 and "at itself" in " ".join(output.split())
    assert store_state(runs) == before


def test_an_evaluation_listed_before_the_run_it_evaluates_imports_with_its_links(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    # the evaluation hangs under the configuration run but evaluates the training run, and
    # starts first: ordered by parent depth and start time alone it came before its source
    members = read_members(small_bundle)
    doc = run_doc(members, EVAL_RUN)
    doc["tags"]["mlflow.parentRunId"] = CONFIG_RUN
    doc["start_time"] = 1
    put_run_doc(members, EVAL_RUN, doc)
    bundle = write_bundle(members, tmp_path / "order.zip")
    fresh_store(tmp_path / "runs")
    code, output, exc = run_import(bundle)
    assert code == 0 and exc is None, output
    id_map = json.loads(output)["bundles"][0]["id_map"]
    from prsa_cli.tracking.store import Store

    tags = Store.open(create=False).client.get_run(id_map[EVAL_RUN]).data.tags
    assert tags["prsa.source_run"] == id_map[TRAIN_RUN] and tags["mlflow.parentRunId"] == id_map[CONFIG_RUN]


def test_a_quote_in_a_searched_tag_value_imports_once(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    members = read_members(small_bundle)
    _set_tag(CONFIG_RUN, "prsa.config_hash", "it's a hash")(members)
    bundle = write_bundle(members, tmp_path / "quote.zip")
    fresh_store(tmp_path / "runs")
    code, output, _ = run_import(bundle)
    assert code == 0, output
    assert json.loads(output)["bundles"][0]["imported"] == {"config": 1, "train": 1, "eval": 1}
    code, output, _ = run_import(bundle)  # found again through the quoted filter: no duplicate
    assert code == 0 and json.loads(output)["bundles"][0]["already_there"] == 3, output


def test_the_small_bundle_imports_cleanly(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path
) -> None:
    runs = fresh_store(tmp_path / "runs")
    code, output, exc = run_import(small_bundle)
    assert code == 0 and exc is None, output
    report = json.loads(output)["bundles"][0]
    assert report["imported"] == {"config": 1, "train": 1, "eval": 1}
    new_train = report["id_map"][TRAIN_RUN]
    assert any(p.name == "final.pt" and new_train in str(p) for p in runs.rglob("*.pt"))


def test_too_many_members_is_refused(
    small_bundle: Path, fresh_store: Callable[[Path], Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bf, "MAX_MEMBERS", 10)
    runs = fresh_store(tmp_path / "runs")
    _assert_refused(small_bundle, runs, store_state(runs), "members, over the limit of 10")
