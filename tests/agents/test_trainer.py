"""The trainer: determinism, exact resume (N + N == 2N), NaN guard, graceful stop, kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from prsa_cli.agents import checkpoint as ckpt
from prsa_cli.agents.config import AnyAgentConfig, IRSACConfig, SACConfig, TD3Config
from prsa_cli.agents.trainer import AgentPolicy, Callback, Trainer
from prsa_cli.errors import CheckpointError, InputError, TrainingError
from tests.agents.toy_env import ToyEnv

REPO = Path(__file__).resolve().parents[2]
SMALL: dict[str, Any] = {
    "actor_hidden": (16, 16),
    "critic_hidden": (16, 16),
    "batch_size": 8,
    "buffer_size": 500,
    "learning_starts": 20,
    "log_every": 7,
}
CONFIGS: dict[str, AnyAgentConfig] = {
    "sac-ipaprec": SACConfig(**SMALL, ipaprec=True, lidar_slice=(0, 4)),
    "irsac": IRSACConfig(**SMALL, icm_feature_hidden=(16, 8), icm_feature_dim=4),
    "irsac-icm-subbatch": IRSACConfig(
        **SMALL, icm_feature_hidden=(16, 8), icm_feature_dim=4, icm_batch_size=3
    ),
    "td3-cln-nstep-per": TD3Config(
        **SMALL, cln=True, lidar_slice=(0, 6), cln_channels=(2, 3), cln_kernel=3, n_step=3, prioritized=True
    ),
}


class Recorder(Callback):
    def __init__(self) -> None:
        self.metrics: list[tuple[int, dict[str, float]]] = []
        self.returns: list[float] = []

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        self.metrics.append((global_step, {k: v for k, v in metrics.items() if k != "charts/SPS"}))

    def on_episode_end(self, episode: Any) -> None:
        self.returns.append(episode.episode_return)


def _trainer(cfg: AnyAgentConfig, total: int, tmp: Path | None = None, seed: int = 0, **kw: Any) -> Trainer:
    return Trainer(ToyEnv, cfg, seed=seed, total_steps=total, checkpoint_dir=tmp, **kw)


def _assert_same_state(a: Trainer, b: Trainer) -> None:
    for name, ma in a.agent.modules.items():
        for (ka, pa), (kb, pb) in zip(
            ma.state_dict().items(), b.agent.modules[name].state_dict().items(), strict=True
        ):
            assert ka == kb and torch.equal(pa, pb), f"{name}.{ka} differs"
    sa, sb = a.agent.state_dict(), b.agent.state_dict()
    for key in sa:
        if key.endswith("_opt"):
            for pid, st in sa[key]["state"].items():
                for k, v in st.items():
                    assert torch.equal(v, sb[key]["state"][pid][k]), f"{key} {pid} {k} differs"
    for arr in ("obs", "next_obs", "actions", "rewards", "terminated", "discounts"):
        np.testing.assert_array_equal(getattr(a.buffer, arr), getattr(b.buffer, arr))
    assert a.episode_log == b.episode_log
    assert (a.global_step, a.n_updates, a.n_episodes) == (b.global_step, b.n_updates, b.n_episodes)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_resume_n_plus_n_equals_2n_bit_for_bit(tmp_path: Path, name: str) -> None:
    cfg, n = CONFIGS[name], 60
    rec_full = Recorder()
    full = _trainer(cfg, 2 * n, callbacks=[rec_full])
    full.run()

    rec_split = Recorder()
    first = _trainer(cfg, n, tmp_path, callbacks=[rec_split])
    assert first.run().last_checkpoint is not None
    second = _trainer(cfg, 2 * n, callbacks=[rec_split])
    assert second.load_checkpoint(tmp_path) is True  # exact: stopped at an episode boundary
    assert second.global_step == n
    second.run()

    _assert_same_state(full, second)
    assert rec_full.returns == rec_split.returns and len(rec_full.returns) == 2 * n // 10
    assert rec_full.metrics == rec_split.metrics and rec_full.metrics


GROUPED_CLN_CHECKPOINT = Path(__file__).parent / "data" / "td3_cln_grouped_60.pt"


def test_a_checkpoint_of_the_grouped_cln_layout_resumes_as_the_uninterrupted_run() -> None:
    """``data/td3_cln_grouped_60.pt`` was written by the code before the CLN's weights were
    stacked per member (80ee8f5: each layer one grouped nn.Conv1d, weight (n·c_out, c_in, k)),
    after 60 steps of td3-cln-nstep-per, seed 0. Resumed here to 120 steps, it must equal a
    120-step run of today's code bit for bit: the weights, the Adam moments, the buffer."""
    payload = ckpt.load_checkpoint(GROUPED_CLN_CHECKPOINT)
    assert payload["agent"]["critic"]["encoder.convs.0.weight"].shape == (2 * 2, 1, 3)  # grouped
    cfg = CONFIGS["td3-cln-nstep-per"]
    full = _trainer(cfg, 120)
    full.run()
    resumed = _trainer(cfg, 120)
    assert resumed.load_checkpoint(GROUPED_CLN_CHECKPOINT) is True
    assert resumed.agent.modules["critic"].state_dict()["encoder.convs.0.weight"].shape == (2, 2, 1, 3)
    resumed.run()
    _assert_same_state(full, resumed)
    for opt in ("actor_opt", "critic_opt"):
        for pid, state in resumed.agent.state_dict()[opt]["state"].items():
            param = [p for g in getattr(resumed.agent, opt).param_groups for p in g["params"]][pid]
            assert state["exp_avg"].shape == param.shape, f"{opt} {pid}"


@pytest.mark.parametrize("name", ["irsac", "irsac-icm-subbatch"])
def test_same_seed_same_losses_and_returns_other_seed_differs(name: str) -> None:
    cfg = CONFIGS[name]
    recs = []
    for seed in (3, 3, 4):
        rec = Recorder()
        _trainer(cfg, 80, seed=seed, callbacks=[rec]).run()
        recs.append(rec)
    assert recs[0].metrics == recs[1].metrics and recs[0].returns == recs[1].returns
    assert recs[0].returns != recs[2].returns


class _PeriodicEval(Callback):
    """The runner's evaluation path: at episode ends, every ``every`` steps, the fixed tasks
    through :func:`run_tasks` with the deterministic policy."""

    def __init__(self, every: int) -> None:
        from prsa_cli.evaluation.episodes import fixed_tasks
        from prsa_cli.simulator.catalog import load_world

        self.every, self.next = every, every
        self.env, self.tasks = _nav_env(), fixed_tasks(load_world("train"), 2, 0)
        self.trainer: Trainer | None = None
        self.results: list[tuple[int, list[str]]] = []

    def evaluate(self) -> list[str]:
        from prsa_cli.evaluation.episodes import run_tasks

        assert self.trainer is not None
        policy = AgentPolicy(self.trainer.agent, self.env.action_space)
        return [e.record.outcome for e in run_tasks(self.env, policy, self.tasks, trajectories=False)]

    def on_episode_end(self, episode: Any) -> None:
        if episode.global_step >= self.next:
            self.results.append((episode.global_step, self.evaluate()))
            self.next += self.every


def _nav_env() -> Any:
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.catalog import load_world

    return MaplessNavEnv(world=load_world("train"), max_episode_steps=30)


def test_evaluation_is_deterministic_and_does_not_perturb_training() -> None:
    cfg = SACConfig(**{**SMALL, "learning_starts": 20})
    plain = Trainer(_nav_env, cfg, seed=0, total_steps=120)
    plain.run()
    evaluation = _PeriodicEval(every=50)
    with_eval = Trainer(_nav_env, cfg, seed=0, total_steps=120, callbacks=[evaluation])
    evaluation.trainer = with_eval
    with_eval.run()
    _assert_same_state(plain, with_eval)
    assert [step for step, _ in evaluation.results] == [60, 120]  # at the episode ends past 50, 100
    again = evaluation.evaluate()
    assert again == evaluation.evaluate() and len(again) == 2


@pytest.mark.parametrize("name", ["sac-ipaprec", "irsac-icm-subbatch"])
def test_nan_loss_stops_with_named_error_and_keeps_last_good_checkpoint(tmp_path: Path, name: str) -> None:
    trainer = Trainer(
        lambda: ToyEnv(nan_after=75),
        CONFIGS[name],
        seed=0,
        total_steps=400,
        checkpoint_dir=tmp_path,
        checkpoint_every=20,
        keep_last_k=2,
    )
    with pytest.raises(
        TrainingError, match=r"non-finite loss 'losses/qf'.*gradient update \d+.*env step \d+"
    ) as err:
        trainer.run()
    assert 75 < trainer.global_step < 100  # NaN rewards from step 76 on reach a batch quickly
    last = ckpt.latest_checkpoint(tmp_path)
    assert last is not None and str(last) in err.value.message
    assert 60 <= int(last.stem.split("_")[1]) <= trainer.global_step  # nothing written after the NaN
    payload = ckpt.load_checkpoint(last)  # ... and the kept one is whole and loadable
    for state in payload["agent"]["actor"].values():
        assert torch.isfinite(state).all()
    assert trainer.global_step < 400


def test_graceful_stop_writes_checkpoint_and_reports_interrupted(tmp_path: Path) -> None:
    class StopMidEpisode(Callback):
        def __init__(self) -> None:
            self.trainer: Trainer | None = None

        def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
            assert self.trainer is not None
            self.trainer.request_stop()

    cb = StopMidEpisode()
    trainer = _trainer(CONFIGS["td3-cln-nstep-per"], 1000, tmp_path, callbacks=[cb])
    cb.trainer = trainer
    result = trainer.run()
    assert result.status == "interrupted"
    assert (
        result.last_checkpoint is not None and result.global_step == 32
    )  # default train_every = 2: updates at steps 20, 22, ..., 32; the 7th flushes metrics
    resumed = _trainer(CONFIGS["td3-cln-nstep-per"], 60)
    assert resumed.load_checkpoint(result.last_checkpoint) is False  # mid-episode: not exact
    assert resumed.run().global_step == 60
    assert resumed.n_episodes >= 3


def test_before_checkpoint_runs_before_the_file_exists_and_on_checkpoint_after(tmp_path: Path) -> None:
    class Order(Callback):
        def __init__(self) -> None:
            self.calls: list[tuple[str, int, bool]] = []

        def before_checkpoint(self, global_step: int) -> None:
            self.calls.append(("before", global_step, any(tmp_path.glob("ckpt_*.pt"))))

        def on_checkpoint(self, global_step: int, path: Path) -> None:
            self.calls.append(("after", global_step, path.is_file()))

    cb = Order()
    _trainer(CONFIGS["sac-ipaprec"], 90, tmp_path, checkpoint_every=40, keep_last_k=1, callbacks=[cb]).run()
    kinds = [kind for kind, _, _ in cb.calls]
    assert kinds == ["before", "after"] * (len(kinds) // 2) and len(kinds) >= 4  # periodic + final
    assert [exists for kind, _, exists in cb.calls if kind == "after"] == [True] * (len(kinds) // 2)
    first_before = cb.calls[0]
    assert first_before[2] is False  # no checkpoint on disk yet when the first one is announced
    assert all(cb.calls[i][1] == cb.calls[i + 1][1] for i in range(0, len(kinds), 2))


def test_resume_refuses_other_spec_unless_forced(tmp_path: Path) -> None:
    _trainer(CONFIGS["sac-ipaprec"], 30, tmp_path).run()
    other = _trainer(CONFIGS["sac-ipaprec"].model_copy(update={"gamma": 0.5}), 60)
    with pytest.raises(CheckpointError, match="spec hash"):
        other.load_checkpoint(tmp_path)
    other.load_checkpoint(tmp_path, force=True)
    assert other.global_step == 30
    td3 = _trainer(CONFIGS["td3-cln-nstep-per"], 60)
    with pytest.raises(CheckpointError, match="does not fit this run"):
        td3.load_checkpoint(tmp_path, force=True)


def test_rejects_non_box_spaces() -> None:
    import gymnasium as gym

    with pytest.raises(InputError, match="action_space"):
        Trainer(gym.make("CartPole-v1"), SACConfig(), seed=0, total_steps=10)


KILL_SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {repo!r})
    from prsa_cli.agents.config import SACConfig
    from prsa_cli.agents.trainer import Trainer
    from tests.agents.toy_env import ToyEnv
    cfg = SACConfig(actor_hidden=(16,), critic_hidden=(16,), batch_size=8, buffer_size=100000,
                    learning_starts=10)
    Trainer(ToyEnv, cfg, seed=1, total_steps=10**7, checkpoint_dir={ckdir!r}, checkpoint_every=40,
            keep_last_k=2).run()
    """
)


def test_kill_9_then_resume_from_last_checkpoint(tmp_path: Path) -> None:
    ckdir = tmp_path / "ck"
    script = tmp_path / "train.py"
    script.write_text(KILL_SCRIPT.format(repo=str(REPO), ckdir=str(ckdir)))
    proc = subprocess.Popen(
        [sys.executable, str(script)], cwd=REPO, env={**os.environ, "PYTHONHASHSEED": "0"}
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(ckpt.list_checkpoints(ckdir)) < 2:
            assert proc.poll() is None, "training subprocess died"
            time.sleep(0.2)
        assert len(ckpt.list_checkpoints(ckdir)) >= 2, "no checkpoint within 120 s"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    last = ckpt.latest_checkpoint(ckdir)
    assert last is not None
    step = int(last.stem.split("_")[1])
    cfg = SACConfig(
        actor_hidden=(16,), critic_hidden=(16,), batch_size=8, buffer_size=100000, learning_starts=10
    )
    resumed = Trainer(ToyEnv, cfg, seed=1, total_steps=step + 50, checkpoint_dir=ckdir)
    assert resumed.load_checkpoint(ckdir) is True
    assert resumed.global_step == step and len(resumed.buffer) == step
    result = resumed.run()
    assert result.status == "completed" and result.global_step == step + 50
    assert len(resumed.buffer) == step + 50


def test_load_policy_gives_the_scaled_mean_action(tmp_path: Path) -> None:
    from prsa_cli.agents.trainer import load_policy

    trainer = _trainer(CONFIGS["irsac"], 40, tmp_path)
    result = trainer.run()
    assert result.last_checkpoint is not None
    env = ToyEnv()
    policy = load_policy(result.last_checkpoint, env)
    obs, _ = env.reset(seed=3)
    policy.reset(env)
    action = policy.act(obs, env)
    expected = trainer.scaler.to_env(trainer.agent.act(obs, deterministic=True))
    np.testing.assert_array_equal(action, expected)
    assert env.action_space.contains(action)
    with pytest.raises(CheckpointError, match="dims"):
        load_policy(result.last_checkpoint, ToyEnv(obs_dim=4))
