"""The typed run layer (tracking.records, .runs, .writes) against a real embedded MLflow store,
read back both through prsa's records and through MLflow's own client (the peer)."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from rich.console import Console

from prsa_cli.evaluation.metrics import METRICS, summary_metrics
from prsa_cli.experiments.spec.models import METRICS as SPEC_METRICS
from prsa_cli.progress import ProgressBar
from prsa_cli.tracking import runs, tags, writes
from prsa_cli.tracking.records import ConfigRun, EvalRun, TrainRun
from prsa_cli.tracking.store import Store
from prsa_cli.tracking.tags import Mode, RunStatus


@pytest.fixture
def store(fast_tmp: Path, monkeypatch: pytest.MonkeyPatch) -> Store:
    monkeypatch.setenv("PRSA_RUNS_DIR", str(fast_tmp / "runs"))
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    return Store.open(create=True)


def _new_train(parent: str, mode: Mode, configuration: str = "c'1") -> writes.NewTrainRun:
    return writes.NewTrainRun(
        parent=parent, experiment="exp", configuration=configuration, seed=3, spec_hash="abc",
        config_hash="def", algorithm="sac", mode=mode, label="C 1", config_index=2, report_json="{}",
        eval_envs=["train", "senv1"], threads=1, variant="", spec_doc={"seed": 3}, spec_toml="seed = 3\n",
        spec_json='{"seed": 3}',
    )  # fmt: skip


def _config_run(store: Store) -> tuple[str, str]:
    exp_id = store.ensure_experiment("exp")
    new = writes.NewConfigRun("exp", "c'1", "def", "sac", "C 1", 2, "{}", "", {"kind": "sac"})
    return exp_id, writes.create_config_run(store, exp_id, new)


def test_a_training_run_is_complete_only_with_its_final_policy(store: Store, tmp_path: Path) -> None:
    exp_id, parent = _config_run(store)
    run_id = writes.create_train_run(store, _new_train(parent, Mode.TRAINED))
    writes.finish(store, run_id, RunStatus.FINISHED)
    run = runs.get_run(store, run_id)
    assert isinstance(run, TrainRun)
    assert (run.finished, run.complete) == (True, False)  # FINISHED, but no model/final.pt
    assert runs.complete_training_run(store, exp_id, "abc") is None
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "final.pt").write_bytes(b"policy")
    writes.log_artifacts(store, run_id, tmp_path / "model", "model")
    run = runs.get_run(store, run_id)
    assert isinstance(run, TrainRun) and run.complete
    found = runs.complete_training_run(store, exp_id, "abc")
    assert found is not None and found.run_id == run_id
    assert [r.run_id for r in runs.latest_train_runs(store, "exp")] == [run_id]


def test_records_read_the_tags_mlflow_holds(store: Store) -> None:
    _, parent = _config_run(store)
    run_id = writes.create_train_run(store, _new_train(parent, Mode.EVALUATION_ONLY))
    writes.finish(store, run_id, RunStatus.FINISHED)
    peer = store.client.get_run(run_id)  # MLflow's own view of the same run
    run = runs.get_run(store, run_id)
    assert isinstance(run, TrainRun)
    assert run.seed == int(peer.data.tags[tags.SEED]) == 3
    assert run.configuration == peer.data.tags[tags.CONFIGURATION] == "c'1"
    assert run.parent == parent and run.label == "C 1" and run.config_index == 2
    assert run.eval_env_labels == ["train", "senv1"]
    assert run.git_commit == peer.data.tags[tags.GIT_COMMIT]
    assert run.status == peer.info.status == RunStatus.FINISHED
    assert run.duration_s == (peer.info.end_time - peer.info.start_time) / 1000.0
    assert run.complete  # a planner has no policy and needs none
    assert isinstance(runs.get_run(store, parent), ConfigRun)


def test_an_evaluation_run_is_a_child_of_the_run_it_evaluates(store: Store) -> None:
    _, parent = _config_run(store)
    train_id = writes.create_train_run(store, _new_train(parent, Mode.TRAINED))
    train = runs.get_run(store, train_id)
    assert isinstance(train, TrainRun)
    new = writes.NewEvalRun(train, "c'1", "C 1", 3, "abc", ["train"], "shield", {"episodes": "5"})
    eval_id = writes.create_eval_run(store, new)
    writes.finish(store, eval_id, RunStatus.FINISHED)
    evaluation = runs.get_run(store, eval_id)
    assert isinstance(evaluation, EvalRun)
    assert (evaluation.source_run, evaluation.parent, evaluation.env_labels) == (
        train_id,
        train_id,
        ["train"],
    )
    assert evaluation.eval_variant == "shield"
    assert runs.deployed_evaluations(train, [evaluation]) == []  # a plain run reads plain evaluations only
    assert store.client.get_run(eval_id).data.params == {"episodes": "5"}


def test_queries_quote_names_that_hold_a_quote(store: Store) -> None:
    exp_id, parent = _config_run(store)
    run_id = writes.create_train_run(store, _new_train(parent, Mode.TRAINED, configuration="it's"))
    assert [r.run_id for r in runs.training_runs_of(store, exp_id, "it's", 3)] == [run_id]
    assert runs.training_runs_of(store, exp_id, "it", 3) == []


def test_a_worker_that_died_leaves_its_run_failed_with_the_reason(store: Store) -> None:
    _, parent = _config_run(store)
    run_id = writes.create_train_run(store, _new_train(parent, Mode.TRAINED))
    writes.mark_worker_died(store, run_id, "killed by signal 9")
    run = runs.get_run(store, run_id)
    assert run.status == RunStatus.FAILED
    assert run.tags[tags.SWEEP_WORKER_DIED] == "killed by signal 9"


def test_the_spec_vocabulary_names_exactly_the_defined_metrics() -> None:
    assert tuple(METRICS) == SPEC_METRICS
    assert set(summary_metrics([])) == {*METRICS, "episodes"}


def test_learner_and_planner_narrow_a_configuration() -> None:
    from prsa_cli.agents.config import IRSACConfig
    from prsa_cli.experiments.spec import load_experiment
    from prsa_cli.planners.config import MoveBaseConfig

    spec = load_experiment(Path("experiments.toml"), "fig10", check_files=False)
    by_kind = {c.algorithm.kind: c for c in spec.configurations}
    learned, planner = by_kind["irsac"], by_kind["movebase"]
    assert isinstance(learned.learner, IRSACConfig) and learned.threads == learned.learner.threads
    assert isinstance(planner.planner, MoveBaseConfig) and planner.threads == 1
    with pytest.raises(ValueError, match="is a planner"):
        _ = planner.learner
    with pytest.raises(ValueError, match="is a learner"):
        _ = learned.planner


def test_the_progress_bar_is_silent_or_one_line_off_a_terminal() -> None:
    buffer = io.StringIO()
    off_terminal = Console(file=buffer, force_terminal=False)
    with ProgressBar(off_terminal, "eval", 10, unit="episodes") as bar:
        bar.advance(3)
    assert buffer.getvalue() == ""
    ProgressBar(off_terminal, "train", 5, unit="steps", announce="training x: 5 steps").stop()
    assert buffer.getvalue() == "training x: 5 steps\n"
    terminal = Console(file=io.StringIO(), force_terminal=True, width=100)
    with ProgressBar(terminal, "eval", 4, unit="episodes") as bar:
        bar.advance(4)
        task = bar._bar.tasks[0]
        assert (task.completed, task.total) == (4, 4)
