"""``prsa bench learn``: the smoke mode end to end, and the time-to-policy arithmetic by hand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from prsa_cli.bench.learn import OURS, PEERS, plan_jobs
from prsa_cli.bench.learn_summary import EvalPoint, LearnRun, first_crossing, summarize
from prsa_cli.cli.app import app
from prsa_cli.errors import InputError

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / "experiments.toml"


def _run(agent: str, seed: int, curve: list[tuple[int, float, float]]) -> LearnRun:
    """A run from (step, training seconds, SR) points, with the crossing fields as the bench fills them."""
    points = [EvalPoint(step=s, train_s=t, sr=sr, cr=0.0, lr=1.0 - sr) for s, t, sr in curve]
    hits = {f"{x:.1f}": first_crossing(points, x) for x in (0.8, 0.9)}
    return LearnRun(
        agent=agent,
        seed=seed,
        steps=points[-1].step,
        points=points,
        steps_to={k: None if p is None else p.step for k, p in hits.items()},
        minutes_to={k: None if p is None else p.train_s / 60 for k, p in hits.items()},
        final_sr=points[-1].sr,
        train_minutes=points[-1].train_s / 60,
        eval_seconds=1.0,
    )


def test_first_crossing_is_the_first_evaluation_at_or_above_the_threshold() -> None:
    points = [
        EvalPoint(step=s, train_s=s / 10, sr=sr, cr=0, lr=0) for s, sr in [(10, 0.5), (20, 0.9), (30, 0.95)]
    ]
    assert first_crossing(points, 0.9) == points[1]  # exactly 0.9 counts
    assert first_crossing(points, 0.8) == points[1]
    assert first_crossing(points, 0.96) is None


def test_summary_compares_the_peer_median_with_our_worst_seed() -> None:
    runs = [
        # ours: 0.9 at 60 s, 120 s, 90 s -> worst 2 min; all end >= 0.9
        _run("irsac", 0, [(10, 60, 0.9), (20, 120, 0.95)]),
        _run("irsac", 1, [(10, 60, 0.5), (20, 120, 0.92)]),
        _run("irsac", 2, [(10, 45, 0.7), (20, 90, 0.91)]),
        # peer: 0.9 at 6, 4 and 5 min -> median 5 min
        _run("sbx_sac", 0, [(10, 360, 0.9)]),
        _run("sbx_sac", 1, [(10, 240, 0.93)]),
        _run("sbx_sac", 2, [(10, 300, 0.9)]),
        # sac: one seed never reaches 0.9 -> no worst time, no ratio, target missed
        _run("sac", 0, [(10, 30, 0.95)]),
        _run("sac", 1, [(10, 30, 0.85)]),
    ]
    summaries, ratios = summarize(runs, list(OURS), list(PEERS))
    by = {s.agent: s for s in summaries}
    assert by["irsac"].minutes_to_09 == [1.0, 2.0, 1.5]
    assert by["irsac"].worst_minutes_to_09 == 2.0 and by["irsac"].median_minutes_to_09 == 1.5
    assert by["irsac"].final_all_ge_09
    assert by["sbx_sac"].median_minutes_to_09 == 5.0
    assert by["sac"].worst_minutes_to_09 is None and not by["sac"].final_all_ge_09
    ratio = {(q.agent, q.peer): q for q in ratios}
    assert ratio["irsac", "sbx_sac"].ratio == 2.5 and ratio["irsac", "sbx_sac"].met is True
    assert ratio["sac", "sbx_sac"].ratio is None and ratio["sac", "sbx_sac"].met is False


def test_a_seed_that_falls_back_below_the_bar_fails_the_end_condition() -> None:
    runs = [_run("irsac", 0, [(10, 60, 0.95), (20, 120, 0.85)]), _run("sbx_sac", 0, [(10, 600, 0.9)])]
    summaries, ratios = summarize(runs, list(OURS), list(PEERS))
    assert {s.agent: s for s in summaries}["irsac"].final_all_ge_09 is False
    (q,) = ratios
    assert q.ratio == 10.0 and q.met is False  # fast to 0.9, but not still there at the end


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_bench_learn_smoke_runs_every_default_agent_side_by_side(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(REPO)  # the default --spec is ./experiments.toml
    out = tmp_path / "learn.json"
    args = ["bench", "learn", "--smoke", "--seeds", "0", "--jobs", "2", "--out", str(out), "--json"]
    result = CliRunner().invoke(app, [*args, "--set", "algorithm.log_every=50"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc == json.loads(out.read_text())
    assert doc["smoke"] is True and doc["jobs"] == 2 and doc["threads_per_job"] == 1
    assert doc["train_every"] == 2  # the peers are given our update frequency
    assert doc["overrides"] == ["algorithm.log_every=50"]  # the result says what it measured
    # and where: speeds from two machines are comparable only with the CPU named
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        lines = cpuinfo.read_text().splitlines()
        names = [ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")]
        assert names and doc["cpu_model"] == names[0]
    assert isinstance(doc["cpu_model"], str) and doc["cpu_model"]
    assert doc["commit"] == "unknown" or len(doc["commit"]) == 40
    runs = {r["agent"]: r for r in doc["runs"]}
    assert set(runs) == {"irsac", "sac", "sb3_sac", "sbx_sac"}
    for run in runs.values():
        assert [p["step"] for p in run["points"]] == [300, 600]
        times = [p["train_s"] for p in run["points"]]
        assert 0 < times[0] < times[1]  # training time only, and it accumulates
        for p in run["points"]:
            assert p["sr"] + p["cr"] + p["lr"] == pytest.approx(1.0)
            assert p["sr"] in (0.0, 1 / 3, 2 / 3, 1.0)  # 3 tasks
        assert run["final_sr"] == run["points"][-1]["sr"]
    assert {(q["agent"], q["peer"]) for q in doc["ratios"]} == {
        (a, p) for a in ("irsac", "sac") for p in ("sb3_sac", "sbx_sac")
    }


def test_bench_learn_refuses_bad_agents_and_seeds() -> None:
    bad = CliRunner().invoke(app, ["bench", "learn", "--agents", "ppo", "--smoke"])
    assert bad.exit_code == 2 and "ppo" in bad.output and "Traceback" not in bad.output
    bad = CliRunner().invoke(app, ["bench", "learn", "--seeds", "a,b", "--smoke"])
    assert bad.exit_code == 2 and "--seeds" in bad.output


def test_set_is_checked_against_each_chosen_agents_own_configuration() -> None:
    """A TD3 key is valid for itd3 alone; with only peers chosen, --set has nothing to change."""
    ok = plan_jobs(["itd3"], [0], steps=100, peer_steps=100, eval_every=50, eval_episodes=1,
                   spec_path=SPEC, overrides=["algorithm.exploration_noise=0.3"])  # fmt: skip
    assert [j.agent for j in ok] == ["itd3"] and ok[0].overrides == ["algorithm.exploration_noise=0.3"]
    with pytest.raises(InputError, match="exploration_noise"):
        plan_jobs(["irsac", "itd3"], [0], steps=100, peer_steps=100, eval_every=50, eval_episodes=1,
                  spec_path=SPEC, overrides=["algorithm.exploration_noise=0.3"])  # fmt: skip
    bad = CliRunner().invoke(app, ["bench", "learn", "--agents", "itd3", "--seeds", "0", "--steps", "100",
                                   "--set", "algorithm.not_a_key=1"])  # fmt: skip
    assert bad.exit_code == 2 and "not_a_key" in bad.output and "Traceback" not in bad.output
    peers_only = CliRunner().invoke(
        app, ["bench", "learn", "--agents", "sb3_sac", "--set", "algorithm.cln=false"]
    )
    assert peers_only.exit_code == 2 and "--set" in peers_only.output and "Traceback" not in peers_only.output


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_killed_benchmark_leaves_no_training_process_behind(tmp_path: Path) -> None:
    """SIGKILL of the driver: its spawned workers get SIGTERM (PR_SET_PDEATHSIG) and exit."""
    import os
    import shutil
    import signal
    import subprocess
    import sys
    import time

    import psutil  # an mlflow dependency

    prsa = shutil.which("prsa") or str(Path(sys.executable).with_name("prsa"))
    args = [prsa, "bench", "learn", "--agents", "sac", "--seeds", "0", "--jobs", "1"]
    args += ["--steps", "50000", "--eval-every", "25000", "--episodes", "3"]
    driver = subprocess.Popen(args, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: list[psutil.Process] = []
        while time.monotonic() < deadline and not workers:
            time.sleep(0.5)
            workers = [
                c for c in psutil.Process(driver.pid).children() if "spawn_main" in " ".join(c.cmdline())
            ]
        assert workers, "the benchmark started no worker process"
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=10)
        _, alive = psutil.wait_procs(workers, timeout=20)
        assert not alive, f"orphaned workers: {[p.pid for p in alive]}"
    finally:
        if driver.poll() is None:
            driver.kill()


def test_our_trainer_is_the_benchmarks_configuration() -> None:
    from prsa_cli.bench.learn import our_trainer
    from prsa_cli.experiments.spec import load_experiment

    spec_path = str(Path(__file__).resolve().parents[2] / "experiments.toml")
    trainer = our_trainer("sac", 100, spec_path=spec_path)
    spec = load_experiment(spec_path, "table3", configurations=["sac-r1"], seeds=[0])
    assert trainer.config == spec.runs()[0].configuration.algorithm
    assert trainer.total_steps == 100 and trainer.seed == 0
