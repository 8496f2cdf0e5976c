"""Metrics on synthetic episode lists whose values were worked out by hand (eqs. 24–26)."""

from __future__ import annotations

import math

import pytest

from prsa_cli.env import metrics as m
from prsa_cli.env.metrics import EpisodeRecord
from prsa_cli.errors import InputError

T_MAX = 500 * 0.1  # [s] 500 steps of 0.1 s
V_MAX = 0.5  # [m/s] -> the farthest an episode can go: 25 m


def record(outcome, steps, path, risk, ret, task_id=None) -> EpisodeRecord:
    return EpisodeRecord(
        world="senv1",
        task_id=task_id,
        start_x=1.0,
        start_y=2.0,
        start_theta=0.5,
        goal_x=4.0,
        goal_y=6.0,
        outcome=outcome,
        steps=steps,
        path_length=path,
        time=steps * 0.1,
        risk_total=risk,
        return_ex=ret,
        score=m.navigation_score(outcome, path, T_MAX, V_MAX),
    )


@pytest.fixture
def episodes() -> list[EpisodeRecord]:
    return [
        record("success", 100, 4.0, 5.0, 80.0, task_id=0),  # S = 1 − 4/25 = 0.84
        record("collision", 20, 1.0, 103.0, -95.0, task_id=1),  # 100 for the crash + 3
        record("lost", 500, 10.0, 0.0, -20.0, task_id=2),
        record("success", 50, 2.0, 0.0, 90.0, task_id=3),  # S = 1 − 2/25 = 0.92
    ]


def test_rates(episodes):
    assert m.success_rate(episodes) == 0.5
    assert m.collision_rate(episodes) == 0.25
    assert m.lost_rate(episodes) == 0.25


def test_risk_index_eq_25():
    # D_risk = 0.6 m, D_coll = 0.35 m
    assert m.risk_index(0.475, False) == pytest.approx(0.5)  # (0.475 − 0.6)/(0.35 − 0.6)
    assert m.risk_index(0.35, False) == pytest.approx(1.0)
    assert m.risk_index(0.6, False) == 0.0
    assert m.risk_index(2.0, False) == 0.0
    assert m.risk_index(0.3, True) == 100.0
    assert m.risk_index(0.5, False, d_risk=1.0) == pytest.approx((0.5 - 1.0) / (0.35 - 1.0))
    assert m.total_risk([0.5, 1.0, 100.0]) == 101.5


def test_mean_navigation_risk_weighs_episodes_equally(episodes):
    # per-episode means: 5/100, 103/20, 0/500, 0/50
    assert m.mean_navigation_risk(episodes) == pytest.approx((0.05 + 5.15 + 0 + 0) / 4)  # 1.3
    assert m.mean_step_risk(episodes) == pytest.approx(108.0 / 670.0)
    assert m.mean_total_risk(episodes) == pytest.approx(27.0)


def test_navigation_score_eq_26(episodes):
    assert m.navigation_score("success", 4.0, T_MAX, V_MAX) == pytest.approx(0.84)
    assert m.navigation_score("collision", 1.0, T_MAX, V_MAX) == -1.0
    assert m.navigation_score("lost", 10.0, T_MAX, V_MAX) == -1.0
    assert m.mean_navigation_score(episodes) == pytest.approx((0.84 - 1.0 - 1.0 + 0.92) / 4)  # −0.06


def test_average_extrinsic_reward_eq_24(episodes):
    assert m.average_extrinsic_reward([1.0, 2.0, 6.0]) == pytest.approx(3.0)
    assert episodes[0].reward_mean == pytest.approx(0.8)
    # per episode: 0.8, −4.75, −0.04, 1.8
    assert m.mean_average_extrinsic_reward(episodes) == pytest.approx(-2.19 / 4)


def test_distance_and_time_of_successful_episodes(episodes):
    assert m.mean_navigation_distance(episodes) == pytest.approx(3.0)
    assert m.mean_navigation_time(episodes) == pytest.approx(7.5)


def test_no_episodes_or_no_success_gives_nan(episodes):
    assert math.isnan(m.success_rate([]))
    assert math.isnan(m.mean_step_risk([]))
    failures = [e for e in episodes if e.outcome != "success"]
    assert math.isnan(m.mean_navigation_distance(failures))
    assert math.isnan(m.mean_navigation_time(failures))


def test_summary_collects_every_metric(episodes):
    s = m.summarize(episodes)
    assert s.episodes == 4 and s.sr == 0.5 and s.cr == 0.25 and s.lr == 0.25
    assert s.mnr == pytest.approx(1.3) and s.mns == pytest.approx(-0.06)
    assert s.mnd == pytest.approx(3.0) and s.mnt == pytest.approx(7.5)


def test_csv_and_json_round_trip(episodes, tmp_path):
    episodes = [*episodes, record("lost", 7, 0.1 + 0.2, 1 / 3, -1e-17)]  # None task id, awkward floats
    assert m.read_records_csv(m.write_records_csv(episodes, tmp_path / "e.csv")) == episodes
    assert m.read_records_json(m.write_records_json(episodes, tmp_path / "e.json")) == episodes
    header = (tmp_path / "e.csv").read_text().splitlines()[0]
    assert header.split(",") == list(m.FIELDS)


def test_a_bad_record_file_names_the_file_the_episode_and_the_field(episodes, tmp_path):
    path = m.write_records_csv(episodes, tmp_path / "e.csv")
    path.write_text(path.read_text().replace("collision", "crashed"))
    with pytest.raises(InputError) as exc:
        m.read_records_csv(path)
    message = exc.value.message
    assert "e.csv" in message and "outcome" in message and "episode 1" in message
    (tmp_path / "x.json").write_text("{")
    with pytest.raises(InputError):
        m.read_records_json(tmp_path / "x.json")


def test_records_validate_their_fields():
    with pytest.raises(ValueError):
        record("success", -1, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        record("success", 3, -1.0, 0.0, 0.0)
