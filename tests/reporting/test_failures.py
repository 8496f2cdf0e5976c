"""Failures by kind: counted from hand-built record sets, and set by the episode loop's rule."""

from __future__ import annotations

from pathlib import Path

from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.evaluation.outcomes import with_failure
from prsa_cli.reporting.eval_sets import EvalSet
from prsa_cli.reporting.failures import failure_rows, failures_csv, failures_markdown, write_failures


def rec(outcome: str, failure: str | None = None) -> EpisodeRecord:
    return EpisodeRecord(
        world="w", task_id=0, start_x=0.0, start_y=0.0, start_theta=0.0, goal_x=1.0, goal_y=0.0,
        outcome=outcome, steps=10, path_length=1.0, time=1.0, risk_total=0.0, return_ex=0.0,
        score=-1.0, failure=failure,
    )  # fmt: skip


def eval_set(label: str, seed: int, env: str, records: list[EpisodeRecord], order: int = 0) -> EvalSet:
    return EvalSet(label.lower(), label, order, seed, env, tuple(records), "t", "e")


def test_counts_by_kind_summed_over_seeds_with_old_records_unclassified() -> None:
    sets = [
        eval_set("MoveBase", 0, "office02", [rec("success"), rec("lost", "give-up"), rec("lost", "give-up")]),
        eval_set("MoveBase", 0, "room02", [rec("lost", "oscillation"), rec("collision", "collision")]),
        eval_set("PRSA", 0, "office02", [rec("lost", "time-out"), rec("success")], order=1),
        # an old PRSA record set: no kinds; its collision still counts as one
        eval_set("PRSA", 1, "office02", [rec("lost"), rec("collision"), rec("success")], order=1),
    ]
    rows = {(r.label, r.env): r for r in failure_rows(sets)}
    assert list(rows) == [("MoveBase", "office02"), ("MoveBase", "room02"), ("PRSA", "office02")]
    mb = rows["MoveBase", "office02"]
    assert (mb.episodes, mb.success, mb.kinds["give-up"], sum(mb.kinds.values())) == (3, 1, 2, 2)
    assert rows["MoveBase", "room02"].kinds == {
        "time-out": 0, "give-up": 0, "collision": 1, "oscillation": 1, "unclassified": 0,
    }  # fmt: skip
    prsa = rows["PRSA", "office02"]
    assert (len(prsa.seeds), prsa.episodes, prsa.success) == (2, 5, 2)
    assert (prsa.kinds["time-out"], prsa.kinds["collision"], prsa.kinds["unclassified"]) == (1, 1, 1)
    assert failures_csv(failure_rows(sets[:1])) == (
        "configuration,env,seeds,episodes,success,time-out,give-up,collision,oscillation,unclassified\n"
        "MoveBase,office02,1,3,1,0,2,0,0,0\n"
    )
    md = failures_markdown(failure_rows(sets[:1]), "safety").splitlines()
    assert md[0] == "# safety: failures by kind"
    assert md[-1] == "| MoveBase | office02 | 1 | 3 | 1 | 0 | 2 | 0 | 0 | 0 |"


def test_write_failures_names_the_files_beside_the_table(tmp_path: Path) -> None:
    rows = failure_rows([eval_set("APF", 0, "senv0", [rec("lost", "time-out")])])
    written = write_failures(rows, tmp_path, "planners", "planners")
    assert [p.name for p in written] == ["planners-failures.md", "planners-failures.csv"]
    assert written[1].read_text().splitlines()[1] == "APF,senv0,1,1,0,1,0,0,0,0"


class _Planner:
    def __init__(self, gave_up: bool, oscillated: bool = False) -> None:
        self.gave_up, self.oscillated = gave_up, oscillated


class _Layer:  # a shield or map guide: keeps the policy it drives as .policy
    def __init__(self, policy: object) -> None:
        self.policy = policy


def test_with_failure_reads_the_give_up_under_the_deployment_layers() -> None:
    lost = rec("lost")
    assert with_failure(lost, _Planner(False)).failure == "time-out"
    assert with_failure(lost, _Layer(_Layer(_Planner(True)))).failure == "give-up"
    assert with_failure(lost, _Layer(_Planner(True, oscillated=True))).failure == "oscillation"
    assert with_failure(rec("collision"), _Planner(True)).failure == "collision"
    assert with_failure(rec("success"), object()).failure is None  # a learned agent has no gave_up
    assert with_failure(lost, object()).failure == "time-out"
