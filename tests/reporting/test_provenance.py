"""The provenance of a report: the commits of its runs, worked by hand on runs made in a real
MLflow store (tags as prsa writes them), and through ``prsa table`` on an imported bundle.

A clean report comes from one commit, none of it from a dirty tree, none resumed at another
commit; every other case is flagged, by name.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from prsa_cli.reporting.provenance import UNKNOWN, RunCode, provenance_of, run_code
from prsa_cli.tracking import tags as t
from prsa_cli.tracking.records import RunRecord
from prsa_cli.tracking.store import Store
from prsa_cli.tracking.tags import RunStatus

A = "a" * 40
B = "b" * 40
REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "data" / "bundles" / "table5-movebase-fixture.zip"


def _record(run_id: str, **extra: str) -> RunRecord:
    return RunRecord(run_id, "0", RunStatus.FINISHED, 0, 1, "", dict(extra), {})


def test_a_run_started_clean_and_resumed_dirty_at_another_commit_is_both_mixed_and_dirty() -> None:
    run = _record(
        "r1",
        **{t.GIT_COMMIT: A, t.GIT_DIRTY: "false", t.RESUME_COMMITS: json.dumps([[A, False], [B, True]])},
    )
    code = run_code(run, "training")
    assert code.commits == (A, A, B) and code.mixed and code.dirty is True and not code.unknown
    plain = run_code(_record("r2", **{t.GIT_COMMIT: A, t.GIT_DIRTY: "false"}), "training")
    assert plain.commits == (A,) and not plain.mixed and plain.dirty is False
    old = run_code(_record("r3"), "evaluation")  # made before evaluations recorded their commit
    assert old.commits == (UNKNOWN,) and old.unknown


def _store(runs_dir: Path) -> Store:
    return Store.open(create=True)


def _run(store: Store, experiment_id: str, **run_tags: str) -> str:
    return str(store.client.create_run(experiment_id, tags=run_tags).info.run_id)


def test_a_reused_run_stands_for_the_run_that_trained_its_policy(seeded_store: Path) -> None:
    store = _store(seeded_store)
    exp = store.ensure_experiment("table4")
    clean = {t.GIT_COMMIT: A, t.GIT_DIRTY: "false"}
    trained = _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "trained", **clean})
    # an imported copy of a run first recorded elsewhere as 'f' * 32
    _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "trained", t.BUNDLE_ORIGIN: "f" * 32, **clean})
    reused = _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "reused", t.POLICY_FROM: trained, **clean})
    via_copy = _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "reused", t.POLICY_FROM: "f" * 32, **clean})
    lost = _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "reused", t.POLICY_FROM: "0" * 32, **clean})
    evaluated = _run(store, exp, **{t.RUN_TYPE: "eval", **clean})

    one = provenance_of(store, [reused, via_copy], [evaluated])
    assert {r.run_id for r in one.runs} == {trained, "f" * 32, evaluated}  # the copy by its original id
    assert one.commits() == {A: 3} and one.clean
    assert one.text() == (
        f"Provenance: 1 evaluation and 2 training run(s), from 1 commit(s): {A[:7]} (3); "
        "clean (one commit, no dirty tree)."
    )

    gone = provenance_of(store, [lost], [evaluated])
    assert not gone.clean and [r.run_id for r in gone.missing] == [lost]
    assert "reused a policy whose training run is not in the store" in gone.text()


def test_several_commits_and_a_dirty_run_are_flagged_by_name(seeded_store: Path) -> None:
    store = _store(seeded_store)
    exp = store.ensure_experiment("table3")
    first = _run(store, exp, **{t.RUN_TYPE: "train", t.GIT_COMMIT: A, t.GIT_DIRTY: "false"})
    dirty = _run(store, exp, **{t.RUN_TYPE: "train", t.GIT_COMMIT: B, t.GIT_DIRTY: "true"})
    report = provenance_of(store, [first, dirty], [])
    assert report.commits() == {A: 1, B: 1} and not report.clean
    assert [r.run_id for r in report.dirty] == [dirty]
    text = report.text()
    assert "from 2 commit(s)" in text and "more than one commit" in text
    assert f"1 from a dirty tree ({dirty[:8]})" in text
    assert report.as_json()["dirty_runs"] == [dirty]


def test_prsa_table_prints_the_commits_of_an_imported_bundle(seeded_store: Path, tmp_path: Path) -> None:
    """The frozen Table 5 MoveBase bundle: its training runs name their commit and dirty flag;
    its evaluations were made before evaluations recorded theirs."""
    from mlflow.tracking import MlflowClient

    from tests.cli.conftest import invoke

    bundle = tmp_path / "table5-movebase.zip"
    shutil.copyfile(FIXTURE, bundle)
    invoke("import", str(bundle))
    client = MlflowClient(tracking_uri=f"sqlite:///{seeded_store / 'mlflow.db'}")
    exp = client.get_experiment_by_name("table5")
    assert exp is not None
    runs = client.search_runs([exp.experiment_id], filter_string=f"tags.`{t.RUN_TYPE}` = 'train'")
    commits = {r.data.tags[t.GIT_COMMIT] for r in runs}
    dirty = sum(r.data.tags.get(t.GIT_DIRTY) == "true" for r in runs)
    assert len(commits) == 1 and dirty == len(runs) == 3  # what the fixture holds

    out = tmp_path / "tables"
    invoke("table", "5", "--spec", str(REPO / "experiments.toml"), "--out", str(out))
    last = (out / "table5.md").read_text().strip().splitlines()[-1]
    (commit,) = commits
    assert last.startswith("Provenance: 3 evaluation and 3 training run(s), from 2 commit(s): ")
    assert f"{commit[:7]} (3)" in last and "unknown (3)" in last
    assert "3 from a dirty tree" in last and "3 of unrecorded origin" in last
    table = json.loads(invoke("table", "5", "--spec", str(REPO / "experiments.toml"), "--json"))
    assert table["provenance"]["clean"] is False and len(table["provenance"]["dirty_runs"]) == 3


def test_a_run_without_a_recorded_tree_state_keeps_a_report_from_being_clean() -> None:
    from prsa_cli.reporting.provenance import Provenance

    known = RunCode("r1", "training", (A,), False)
    assert Provenance((known,)).clean
    report = Provenance((known, RunCode("r2", "evaluation", (A,), None)))  # a Docker run: no git
    assert not report.clean and report.commits() == {A: 2}
    assert report.text().endswith("FLAGGED: 1 of unrecorded origin (r2).")


def test_a_bundle_names_a_reused_policy_by_the_original_id_of_its_source(seeded_store: Path) -> None:
    """An imported copy's local id means nothing in another store: the export writes the
    source's original id, which a fresh store finds again as ``prsa.bundle.origin_run``."""
    from prsa_cli.tracking.bundle import _exported_tags, _policy_origin

    store = _store(seeded_store)
    exp = store.ensure_experiment("table4")
    copy = _run(store, exp, **{t.RUN_TYPE: "train", t.BUNDLE_ORIGIN: "f" * 32})
    reused = _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "reused", t.POLICY_FROM: copy})
    elsewhere = _run(store, exp, **{t.RUN_TYPE: "train", t.MODE: "reused", t.POLICY_FROM: "e" * 32})
    run = store.client.get_run(reused)
    assert _policy_origin(store, run) == "f" * 32
    assert _exported_tags(run, {}, _policy_origin(store, run))[t.POLICY_FROM] == "f" * 32
    assert _policy_origin(store, store.client.get_run(elsewhere)) == "e" * 32  # kept as it is
