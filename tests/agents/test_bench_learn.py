"""``prsa bench learn``: the smoke mode end to end, the time-to-policy arithmetic by hand, and
the matched peers' hyperparameters against our ``sac``'s resolved configuration."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from prsa_cli.agents.config import SACConfig
from prsa_cli.bench.learn import OURS, SMOKE, make_learner, peer_settings, plan_jobs
from prsa_cli.bench.learn_peers import PEERS
from prsa_cli.bench.learn_summary import EvalPoint, LearnRun, first_crossing, summarize
from prsa_cli.cli.app import app
from prsa_cli.errors import InputError
from prsa_cli.experiments.spec import load_experiment

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO / "experiments.toml"
PEER_SETTINGS = {name: peer.settings for name, peer in PEERS.items()}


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
    summaries, ratios = summarize(runs, list(OURS), PEER_SETTINGS)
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
    summaries, ratios = summarize(runs, list(OURS), PEER_SETTINGS)
    assert {s.agent: s for s in summaries}["irsac"].final_all_ge_09 is False
    (q,) = ratios
    assert q.ratio == 10.0 and q.met is False  # fast to 0.9, but not still there at the end


def test_each_of_ours_gets_both_ratios_against_defaults_and_against_matched_settings() -> None:
    runs = [
        # irsac: 0.9 at 1.0, 2.0, 1.5 min -> worst 2 min; sac: 0.5, 1.2 min -> worst 1.2 min
        _run("irsac", 0, [(10, 60, 0.9)]),
        _run("irsac", 1, [(10, 120, 0.92)]),
        _run("irsac", 2, [(10, 90, 0.91)]),
        _run("sac", 0, [(10, 30, 0.95)]),
        _run("sac", 1, [(10, 72, 0.9)]),
        # SBX with its defaults: 6, 4, 5 min -> median 5; with our settings: 1.8, 3.0, 2.4 -> median 2.4
        _run("sbx_sac", 0, [(10, 360, 0.9)]),
        _run("sbx_sac", 1, [(10, 240, 0.9)]),
        _run("sbx_sac", 2, [(10, 300, 0.9)]),
        _run("sbx_sac_matched", 0, [(10, 108, 0.9)]),
        _run("sbx_sac_matched", 1, [(10, 180, 0.9)]),
        _run("sbx_sac_matched", 2, [(10, 144, 0.9)]),
        # SB3 with our settings: one seed never reaches 0.9 -> no median, no ratio
        _run("sb3_sac_matched", 0, [(10, 60, 0.9)]),
        _run("sb3_sac_matched", 1, [(10, 60, 0.7)]),
    ]
    _, ratios = summarize(runs, list(OURS), PEER_SETTINGS)
    got = {(q.agent, q.peer): (q.settings, q.ratio, q.target, q.met) for q in ratios}
    assert got == {
        ("irsac", "sbx_sac"): ("defaults", 2.5, 2.0, True),  # 5 / 2
        ("sac", "sbx_sac"): ("defaults", 4.167, 4.0, True),  # 5 / 1.2
        ("irsac", "sbx_sac_matched"): ("matched", 1.2, None, None),  # 2.4 / 2
        ("sac", "sbx_sac_matched"): ("matched", 2.0, None, None),  # 2.4 / 1.2
        ("irsac", "sb3_sac_matched"): ("matched", None, None, None),
        ("sac", "sb3_sac_matched"): ("matched", None, None, None),
    }
    # per agent of ours, the peers in PEERS' order: defaults first, then matched
    assert [q.peer for q in ratios if q.agent == "sac"] == ["sbx_sac", "sb3_sac_matched", "sbx_sac_matched"]


def _peer_hyperparameters(agent: str, model: Any) -> dict[str, object]:
    """What the constructed SB3 / SBX model holds, read back from its networks and optimizers."""
    import torch

    common = {
        "batch_size": model.batch_size,
        "buffer_size": model.buffer_size,
        "learning_starts": model.learning_starts,
        "gamma": model.gamma,
        "tau": model.tau,
        "train_every": model.train_freq.frequency,
        "gradient_steps": model.gradient_steps,
        "target_entropy": float(model.target_entropy),
    }
    if PEERS[agent].library.package == "stable_baselines3":

        def linear(net: Any) -> list[int]:
            return [m.out_features for m in net if isinstance(m, torch.nn.Linear)]

        critics = [linear(q)[:-1] for q in model.critic.q_networks]
        assert all(c == critics[0] for c in critics)
        return common | {
            "actor_hidden": linear(model.actor.latent_pi),
            "critic_hidden": critics[0],
            "n_critics": len(critics),
            "lr_actor": model.actor.optimizer.param_groups[0]["lr"],
            "lr_critic": model.critic.optimizer.param_groups[0]["lr"],
            "lr_alpha": model.ent_coef_optimizer.param_groups[0]["lr"],
            "alpha_init": float(model.log_ent_coef.exp().item()),
        }
    actor = model.policy.actor_state.params["params"]
    (critic,) = model.policy.qf_state.params["params"].values()  # the vmapped critics

    def widths(layers: Any) -> list[int]:
        return [layers[f"Dense_{i}"]["kernel"].shape[-1] for i in range(len(layers))]

    ent_coef = model.ent_coef_state
    sbx = {
        "actor_hidden": widths(actor)[:-2],  # then the mean and log σ heads
        "critic_hidden": widths(critic)[:-1],
        "n_critics": critic["Dense_0"]["kernel"].shape[0],
        "lr_actor": float(model.policy.actor_state.opt_state.hyperparams["learning_rate"]),
        "lr_critic": float(model.policy.qf_state.opt_state.hyperparams["learning_rate"]),
        "lr_alpha": model.lr_schedule(1),  # SBX: the temperature's Adam takes the actor's rate
        "alpha_init": float(ent_coef.apply_fn({"params": ent_coef.params})),
    }
    return common | sbx


@pytest.mark.parametrize(
    "overrides",
    [[], ["algorithm.batch_size=64", "algorithm.critic_hidden=[96,48]", "algorithm.lr_critic=5e-4"]],
    ids=["spec", "with --set"],
)
def test_the_matched_peers_get_our_sacs_resolved_hyperparameters(monkeypatch, overrides: list[str]) -> None:
    """Built as the benchmark builds them, and read back from the models: every setting of our
    ``sac`` (as the spec and ``--set`` resolve it) that the peer has an argument for, and each
    that it lacks named in its settings (both peers learn α at the actor's rate)."""
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    exp, name = OURS["sac"]
    spec = load_experiment(SPEC, exp, overrides=overrides, seeds=[0], configurations=[name])
    ours = spec.runs()[0].configuration.algorithm
    assert isinstance(ours, SACConfig)
    jobs = plan_jobs(["sb3_sac_matched", "sbx_sac_matched"], [0], steps=100, peer_steps=100, eval_every=50,
                     eval_episodes=1, spec_path=SPEC, overrides=overrides)  # fmt: skip
    for job in jobs:
        learner, config = make_learner(job)
        assert config.env == spec.runs()[0].configuration.env  # our sac's env too
        got = _peer_hyperparameters(job.agent, learner.model)  # type: ignore[attr-defined]
        sb3 = PEERS[job.agent].library.package == "stable_baselines3"
        act_dim = learner.model.action_space.shape[0]  # type: ignore[attr-defined]

        def approx(x: float) -> Any:  # SBX holds its rates in float32
            return pytest.approx(x, rel=1e-6)

        want = {
            "batch_size": ours.batch_size,
            "buffer_size": ours.buffer_size,
            "learning_starts": ours.learning_starts,
            "gamma": approx(ours.gamma),
            "tau": approx(ours.tau),
            "train_every": ours.train_every,
            "gradient_steps": ours.gradient_steps,
            "target_entropy": approx(-act_dim if ours.target_entropy is None else ours.target_entropy),
            "actor_hidden": list(ours.actor_hidden),
            "critic_hidden": list(ours.critic_hidden),
            "n_critics": 2,
            "lr_actor": approx(ours.lr_actor),
            "lr_critic": approx(ours.lr_actor if sb3 else ours.lr_critic),  # SB3: one rate for both
            "lr_alpha": approx(ours.lr_actor),
            "alpha_init": approx(ours.alpha_init),
        }
        assert got == want, job.agent
        assert job.train_every == ours.train_every
        unmatched = peer_settings(job).unmatched
        assert any(u.startswith("lr_alpha") for u in unmatched) == (ours.lr_alpha != ours.lr_actor)
        assert any(u.startswith("lr_critic") for u in unmatched) == (sb3 and ours.lr_critic != ours.lr_actor)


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
    assert set(runs) == {"irsac", "sac", "sb3_sac", "sbx_sac", "sb3_sac_matched", "sbx_sac_matched"}
    for run in runs.values():
        assert [p["step"] for p in run["points"]] == [300, 600]
        times = [p["train_s"] for p in run["points"]]
        assert 0 < times[0] < times[1]  # training time only, and it accumulates
        for p in run["points"]:
            assert p["sr"] + p["cr"] + p["lr"] == pytest.approx(1.0)
            assert p["sr"] in (0.0, 1 / 3, 2 / 3, 1.0)  # 3 tasks
        assert run["final_sr"] == run["points"][-1]["sr"]
    assert {(q["agent"], q["peer"], q["settings"]) for q in doc["ratios"]} == {
        (a, p + suffix, settings)
        for a in ("irsac", "sac")
        for p in ("sb3_sac", "sbx_sac")
        for suffix, settings in (("", "defaults"), ("_matched", "matched"))
    }
    # the peers with their defaults get our update frequency and the smoke's warm-up only;
    # the matched ones the smoke's warm-up within our sac's settings as this run resolved them
    given = {agent: s["arguments"] for agent, s in doc["peer_settings"].items()}
    warm_up = SMOKE["learning_starts"]
    defaults = {"train_freq": doc["train_every"], "gradient_steps": 1, "learning_starts": warm_up}
    assert given["sbx_sac"] == given["sb3_sac"] == defaults
    sets = ["algorithm.log_every=50", f"algorithm.learning_starts={warm_up}"]
    exp, name = OURS["sac"]
    sac = load_experiment(SPEC, exp, overrides=sets, seeds=[0], configurations=[name]).runs()[0].configuration
    assert isinstance(sac.algorithm, SACConfig)
    for agent in ("sb3_sac_matched", "sbx_sac_matched"):
        assert given[agent]["learning_starts"] == warm_up
        assert given[agent]["batch_size"] == sac.algorithm.batch_size
        assert given[agent]["learning_rate"] == sac.algorithm.lr_actor
        assert given[agent]["policy_kwargs"]["net_arch"]["pi"] == list(sac.algorithm.actor_hidden)
    assert given["sbx_sac_matched"]["qf_learning_rate"] == sac.algorithm.lr_critic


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
    # a matched peer trains with our sac's configuration, so --set is checked against that
    matched = CliRunner().invoke(app, ["bench", "learn", "--agents", "sbx_sac_matched", "--seeds", "0",
                                       "--steps", "100", "--set", "algorithm.icm_lambda=0.2"])  # fmt: skip
    assert matched.exit_code == 2 and "icm_lambda" in matched.output and "Traceback" not in matched.output
    ok = plan_jobs(["sb3_sac", "sbx_sac_matched"], [0], steps=100, peer_steps=100, eval_every=50,
                   eval_episodes=1, spec_path=SPEC, overrides=["algorithm.train_every=4"])  # fmt: skip
    assert [(j.agent, j.train_every) for j in ok] == [("sb3_sac", 4), ("sbx_sac_matched", 4)]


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
