"""The optional failure kind of an episode record: set by rule, absent in old records."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.errors import InputError

OLD_RECORD = {  # an episode record as written before the failure field existed
    "world": "office02", "task_id": 3, "start_x": 1.0, "start_y": 2.0, "start_theta": 0.0,
    "goal_x": 4.0, "goal_y": 2.0, "outcome": "lost", "steps": 3000, "path_length": 0.01,
    "time": 300.0, "risk_total": 0.0, "return_ex": -12.5, "score": -1.0,
}  # fmt: skip


@pytest.mark.parametrize(
    ("outcome", "gave_up", "oscillated", "kind"),
    [
        ("success", False, False, None),
        ("success", True, False, None),  # reached before the give-up could matter
        ("collision", False, False, "collision"),
        ("collision", True, False, "collision"),  # stopped after giving up, then hit by a mover
        ("lost", False, False, "time-out"),
        ("lost", True, False, "give-up"),
        ("lost", True, True, "oscillation"),
        ("lost", False, True, "time-out"),  # oscillation only counts for a policy that gave up
    ],
)
def test_failure_kind_by_rule(outcome, gave_up, oscillated, kind) -> None:
    assert m.failure_kind(outcome, gave_up, oscillated) == kind


def test_an_old_record_reads_with_no_failure_kind(tmp_path: Path) -> None:
    path = tmp_path / "old.json"
    path.write_text(json.dumps([OLD_RECORD]))
    (record,) = m.read_records_json(path)
    assert record.failure is None and record.outcome == "lost"
    csv_path = tmp_path / "old.csv"
    csv_path.write_text(",".join(OLD_RECORD) + "\n" + ",".join(str(v) for v in OLD_RECORD.values()) + "\n")
    assert m.read_records_csv(csv_path) == [record]


def test_a_failure_kind_round_trips_through_json_and_csv(tmp_path: Path) -> None:
    record = EpisodeRecord.model_validate({**OLD_RECORD, "failure": "give-up"})
    assert m.read_records_json(m.write_records_json([record], tmp_path / "r.json")) == [record]
    assert m.read_records_csv(m.write_records_csv([record], tmp_path / "r.csv")) == [record]


def test_an_unknown_failure_kind_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps([{**OLD_RECORD, "failure": "tired"}]))
    with pytest.raises(InputError, match="failure"):
        m.read_records_json(path)
