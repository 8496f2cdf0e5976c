"""Each loss against a hand computation on a tiny network (float64 numpy reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from prsa_cli.agents.base import check_finite
from prsa_cli.agents.buffer import ReplayBatch
from prsa_cli.agents.config import IRSACConfig, SACConfig, TD3Config
from prsa_cli.agents.icm import ICM, icm_loss, intrinsic_reward
from prsa_cli.agents.networks import EnsembleLinear, frozen, squashed_gaussian
from prsa_cli.agents.sac import SAC
from prsa_cli.agents.td3 import TD3, td3_actor_loss, td3_critic_loss, td3_smoothed_action, td3_target
from prsa_cli.errors import TrainingError
from tests.agents.reference import (
    critic_np,
    mlp_np,
    n_layers,
    np_params,
    squashed_logp_naive,
    t64,
)

B, OBS, ACT = 5, 3, 2


def _batch(seed: int = 0, terminated: tuple[float, ...] = (0, 1, 0, 0, 1)) -> ReplayBatch:
    rng = np.random.default_rng(seed)
    return ReplayBatch(
        obs=t64(rng.standard_normal((B, OBS))),
        actions=t64(rng.uniform(-1, 1, (B, ACT))),
        rewards=t64(rng.standard_normal(B)),
        next_obs=t64(rng.standard_normal((B, OBS))),
        terminated=t64(np.array(terminated, float)),
        discounts=t64(np.full(B, 0.9)),
        weights=t64(np.ones(B)),
        indices=torch.arange(B),
    )


def _np(b: torch.Tensor) -> np.ndarray:
    return b.double().numpy()


# ---- tanh-squashed Gaussian log-probability ----------------------------------------------


def test_tanh_log_prob_matches_closed_form() -> None:
    rng = np.random.default_rng(1)
    mean, log_std, eps = rng.normal(0, 1, (64, 3)), rng.uniform(-2, 0.5, (64, 3)), rng.normal(0, 1, (64, 3))
    a, logp = squashed_gaussian(t64(mean), t64(log_std), t64(eps))
    a_ref, logp_ref = squashed_logp_naive(mean, log_std, eps)
    np.testing.assert_allclose(_np(a), a_ref, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(_np(logp), logp_ref, rtol=1e-5, atol=1e-4)


def test_tanh_log_prob_matches_numerical_density() -> None:
    """1-D: density of a = tanh(u), u ~ N(μ, σ²), by differencing its CDF Φ((atanh a - μ)/σ)."""
    mu, log_std = 0.3, -0.4
    sigma = math.exp(log_std)
    for eps in (-1.5, -0.2, 0.0, 0.7, 1.9):
        a, logp = squashed_gaussian(torch.tensor([[mu]]), torch.tensor([[log_std]]), torch.tensor([[eps]]))
        x, h = float(a), 1e-5

        def cdf(y: float) -> float:
            return 0.5 * (1.0 + math.erf((math.atanh(y) - mu) / (sigma * math.sqrt(2.0))))

        density = (cdf(x + h) - cdf(x - h)) / (2 * h)
        assert float(logp) == pytest.approx(math.log(density), abs=2e-4)


def test_tanh_log_prob_matches_sb3_peer() -> None:
    import stable_baselines3.common.distributions as sb3  # the peer (bench extra, installed by CI)

    rng = np.random.default_rng(2)
    mean, log_std, eps = (
        rng.normal(0, 0.5, (32, 2)),
        rng.uniform(-1.5, 0.0, (32, 2)),
        rng.normal(0, 1, (32, 2)),
    )
    a, logp = squashed_gaussian(t64(mean), t64(log_std), t64(eps))
    dist = sb3.SquashedDiagGaussianDistribution(2).proba_distribution(t64(mean), t64(log_std))
    gaussian_actions = t64(mean) + t64(log_std).exp() * t64(eps)
    sb3_logp = dist.log_prob(a, gaussian_actions)  # SB3 adds 1e-6 inside its log(1 - a²)
    np.testing.assert_allclose(_np(logp), _np(sb3_logp), rtol=1e-3, atol=2e-3)


# ---- SAC: critic target, critic loss, actor loss, α loss, Polyak ------------------------------


@pytest.mark.parametrize("alpha_init", [1.0, 0.2])
def test_sac_actor_alpha_and_polyak_match_hand_computation(alpha_init: float) -> None:
    torch.manual_seed(0)
    cfg = SACConfig(
        actor_hidden=(4,),
        critic_hidden=(4, 3),
        batch_size=B,
        buffer_size=10,
        gamma=0.9,
        tau=0.1,
        alpha_init=alpha_init,
    )
    agent = SAC(cfg, OBS, ACT, seed=3)
    batch = _batch()
    actor0, critic_t0 = np_params(agent.actor), np_params(agent.critic_target)
    log_alpha0 = float(agent.log_alpha.detach())
    gen = torch.Generator()
    gen.set_state(agent.generator.get_state())
    _eps_next = torch.randn(B, ACT, generator=gen)  # drawn first, for the critic target
    eps_pi = _np(torch.randn(B, ACT, generator=gen))

    metrics = agent.update(batch, update_index=0)

    def actor_np(p: dict[str, np.ndarray], obs: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = mlp_np(p, "net.", obs, 2)
        mean, log_std = out[:, :ACT], np.clip(out[:, ACT:], -20, 2)
        return squashed_logp_naive(mean, log_std, eps)

    alpha = math.exp(log_alpha0)
    obs = _np(batch.obs)
    # eq. (7) and the α loss use the pre-update actor and the *updated* critics
    critic1 = np_params(agent.critic)
    a_pi, logp_pi = actor_np(actor0, obs, eps_pi)
    q_pi = critic_np(critic1, obs, a_pi, 3).min(axis=0)
    np.testing.assert_allclose(
        float(metrics["losses/actor"]), np.mean(alpha * logp_pi - q_pi), rtol=1e-5, atol=1e-6
    )
    np.testing.assert_allclose(
        float(metrics["losses/alpha"]), -np.mean(log_alpha0 * (logp_pi - ACT)), rtol=1e-5, atol=1e-6
    )
    # Polyak: ξ̄ ← (1 - τ) ξ̄ + τ ξ
    critic_t1 = np_params(agent.critic_target)
    for k in critic_t0:
        np.testing.assert_allclose(critic_t1[k], 0.9 * critic_t0[k] + 0.1 * critic1[k], rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("alpha_init", [1.0, 0.2])
def test_sac_critic_loss_matches_hand_computation(alpha_init: float) -> None:
    """Critic loss eq. (5) with the target eq. (6), from the pre-update networks."""
    torch.manual_seed(0)
    cfg = SACConfig(
        actor_hidden=(4,),
        critic_hidden=(4, 3),
        batch_size=B,
        buffer_size=10,
        gamma=0.9,
        tau=0.1,
        alpha_init=alpha_init,
    )
    agent = SAC(cfg, OBS, ACT, seed=3)
    batch = _batch()
    actor0, critic0, critic_t0 = (
        np_params(agent.actor),
        np_params(agent.critic),
        np_params(agent.critic_target),
    )
    gen = torch.Generator()
    gen.set_state(agent.generator.get_state())
    eps_next = _np(torch.randn(B, ACT, generator=gen))
    metrics = agent.update(batch, update_index=0)
    out = mlp_np(actor0, "net.", _np(batch.next_obs), 2)
    a_next, logp_next = squashed_logp_naive(out[:, :ACT], np.clip(out[:, ACT:], -20, 2), eps_next)
    q_next = critic_np(critic_t0, _np(batch.next_obs), a_next, 3).min(axis=0)
    target = _np(batch.rewards) + (1 - _np(batch.terminated)) * 0.9 * (q_next - alpha_init * logp_next)
    q = critic_np(critic0, _np(batch.obs), _np(batch.actions), 3)
    expected = sum(0.5 * np.mean((q[k] - target) ** 2) for k in range(2))
    np.testing.assert_allclose(float(metrics["losses/qf"]), expected, rtol=1e-5, atol=1e-6)


def test_ensemble_critic_equals_separate_networks() -> None:
    torch.manual_seed(1)
    agent = SAC(SACConfig(critic_hidden=(7, 5), batch_size=4, buffer_size=8), OBS, ACT, seed=0)
    batch = _batch()
    q = agent.critic(batch.obs, batch.actions)
    ref = critic_np(np_params(agent.critic), _np(batch.obs), _np(batch.actions), n_layers(agent.critic))
    np.testing.assert_allclose(_np(q.detach()), ref, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("ipaprec", [False, True])
def test_min_through_frozen_critics_equals_autograd_of_the_min(ipaprec: bool) -> None:
    """min_k Q_k(s, a) inside ``frozen``: the same value and action gradient as with the
    weights live, and no gradient reaches (or is computed for) the critics' parameters."""
    torch.manual_seed(5)
    cfg = SACConfig(critic_hidden=(6, 5), batch_size=4, buffer_size=8, ipaprec=ipaprec, lidar_slice=(0, 2))
    agent = SAC(cfg, OBS, ACT, seed=0)
    obs = torch.randn(64, OBS).abs()
    act1 = torch.rand(64, ACT).mul(2).sub(1).requires_grad_(True)
    act2 = act1.detach().clone().requires_grad_(True)
    with torch.no_grad():  # centre member 1 on member 0, so each is the min for some samples
        both = agent.critic(obs, act1)
        last = agent.critic.layers[-1]
        assert isinstance(last, EnsembleLinear)
        last.bias[1] += (both[0] - both[1]).mean()
    q_ref = agent.critic(obs, act1).min(dim=0).values
    (a_grad_ref,) = torch.autograd.grad((q_ref * torch.arange(64.0)).sum(), [act1])
    with frozen(agent.critic):
        q = agent.critic(obs, act2).min(dim=0).values
    (q * torch.arange(64.0)).sum().backward()
    torch.testing.assert_close(q, q_ref.detach())
    assert act2.grad is not None
    torch.testing.assert_close(act2.grad, a_grad_ref, rtol=1e-5, atol=1e-6)
    assert all(p.grad is None for p in agent.critic.parameters())
    assert all(p.requires_grad for p in agent.critic.parameters())  # restored after the block
    both = agent.critic(obs, act1.detach())
    assert bool((both[0] < both[1]).any()) and bool((both[1] < both[0]).any())  # both members used


def test_frozen_critic_passes_gradient_to_actions_only() -> None:
    agent = SAC(SACConfig(batch_size=4, buffer_size=8), OBS, ACT, seed=0)
    batch = _batch()
    act = batch.actions.clone().requires_grad_(True)
    with frozen(agent.critic):
        agent.critic(batch.obs, act).sum().backward()
    assert act.grad is not None and torch.count_nonzero(act.grad) > 0
    assert all(p.grad is None for p in agent.critic.parameters())


def test_frozen_restores_requires_grad_after_an_error() -> None:
    agent = SAC(SACConfig(batch_size=4, buffer_size=8), OBS, ACT, seed=0)
    with pytest.raises(RuntimeError, match="boom"), frozen(agent.critic):
        assert not any(p.requires_grad for p in agent.critic.parameters())
        raise RuntimeError("boom")
    assert all(p.requires_grad for p in agent.critic.parameters())


# ---- ICM ------------------------------------------------------------------------------------


def test_icm_losses_and_intrinsic_reward_match_hand_computation() -> None:
    torch.manual_seed(2)
    icm = ICM(OBS, ACT, feature_hidden=(5, 4), feature_dim=3, inverse_hidden=4, forward_hidden=6)
    batch = _batch(1)
    p = np_params(icm)
    obs, act, nobs = _np(batch.obs), _np(batch.actions), _np(batch.next_obs)
    phi, phi_n = mlp_np(p, "feature.", obs, 3), mlp_np(p, "feature.", nobs, 3)
    a_hat = np.tanh(mlp_np(p, "inverse.", np.concatenate([phi, phi_n], 1), 2))
    phi_hat = mlp_np(p, "forward_model.", np.concatenate([phi, act], 1), 2)
    l_fm = 0.5 * ((phi_n - phi_hat) ** 2).sum(1)  # eq. (21)
    l_im = 0.5 * ((act - a_hat) ** 2).sum(1)  # eq. (20)
    lam, sigma = 0.37, 0.2

    terms = icm.terms(batch.obs, batch.actions, batch.next_obs)
    total, fm, im = icm_loss(terms, sigma)
    np.testing.assert_allclose(float(fm.detach()), l_fm.mean(), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(float(im.detach()), l_im.mean(), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(
        float(total.detach()), sigma * l_fm.mean() + (1 - sigma) * l_im.mean(), rtol=1e-5
    )
    r_in = intrinsic_reward(terms, lam)  # eq. (22): λ/2·‖φ' - φ̂'‖²
    np.testing.assert_allclose(_np(r_in), lam / 2 * ((phi_n - phi_hat) ** 2).sum(1), rtol=1e-5, atol=1e-7)
    assert not r_in.requires_grad

    # L_FM trains the forward model only; L_IM trains features and the inverse model
    fm.backward(retain_graph=True)  # type: ignore[no-untyped-call]  # torch: Tensor.backward is unannotated
    assert all(q.grad is None for q in icm.feature.parameters())
    assert all(q.grad is not None for q in icm.forward_model.parameters())
    im.backward()  # type: ignore[no-untyped-call]  # torch: Tensor.backward is unannotated
    assert all(q.grad is not None and torch.count_nonzero(q.grad) > 0 for q in icm.feature.parameters())


@pytest.mark.parametrize("icm_batch_size", [None, 2])
def test_irsac_critic_target_adds_intrinsic_reward_from_pre_update_icm(icm_batch_size: int | None) -> None:
    """r = r_ex + r_in with r_in from the ICM *before* its step (Algorithm 1 order), for
    every row of the batch also when the ICM's losses use a sub-batch."""
    torch.manual_seed(4)
    cfg = IRSACConfig(
        actor_hidden=(4,),
        critic_hidden=(4,),
        batch_size=B,
        buffer_size=10,
        icm_lambda=3.0,
        icm_feature_hidden=(6,),
        icm_feature_dim=3,
        icm_batch_size=icm_batch_size,
    )
    agent = SAC(cfg, OBS, ACT, seed=5)
    batch = _batch(2)
    assert agent.icm is not None
    with torch.no_grad():
        r_in_expected = intrinsic_reward(agent.icm.terms(batch.obs, batch.actions, batch.next_obs), 3.0)
    metrics = agent.update(batch, 0)
    np.testing.assert_allclose(
        float(metrics["charts/intrinsic_reward"]), float(r_in_expected.mean()), rtol=1e-6
    )
    # the ICM did take its step
    with torch.no_grad():
        r_in_after = intrinsic_reward(agent.icm.terms(batch.obs, batch.actions, batch.next_obs), 3.0)
    assert not torch.equal(r_in_after, r_in_expected)


def test_icm_split_terms_equal_the_full_pass_and_train_on_the_head_rows_only() -> None:
    torch.manual_seed(6)
    icm = ICM(OBS, ACT, feature_hidden=(5, 4), feature_dim=3, inverse_hidden=4, forward_hidden=6)
    batch = _batch(3)
    full = icm.terms(batch.obs, batch.actions, batch.next_obs)
    head, forward_error = icm.split_terms(batch.obs, batch.actions, batch.next_obs, 2)
    torch.testing.assert_close(head.forward_error, full.forward_error[:2])
    torch.testing.assert_close(head.inverse_error, full.inverse_error[:2])
    torch.testing.assert_close(forward_error, full.forward_error.detach())  # r_in / λ for every row
    assert not forward_error.requires_grad and head.inverse_error.requires_grad
    # the head's gradient equals the gradient of the same loss computed on the two rows alone
    alone = icm.terms(batch.obs[:2], batch.actions[:2], batch.next_obs[:2])
    g_split = torch.autograd.grad(icm_loss(head, 0.2)[0], list(icm.parameters()), allow_unused=True)
    g_alone = torch.autograd.grad(icm_loss(alone, 0.2)[0], list(icm.parameters()), allow_unused=True)
    for a, b in zip(g_split, g_alone, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            torch.testing.assert_close(a, b)


@pytest.mark.slow
def test_icm_sub_batch_loss_is_an_unbiased_estimate_of_the_full_batch_loss() -> None:
    """Mean over many replay batches of the first-k-rows loss = the mean full-batch loss."""
    from prsa_cli.agents.buffer import ReplayBuffer

    torch.manual_seed(7)
    icm = ICM(OBS, ACT, feature_hidden=(8, 6), feature_dim=4, inverse_hidden=5, forward_hidden=6)
    buffer = ReplayBuffer(OBS, ACT, capacity=64, seed=11)
    rng = np.random.default_rng(12)
    for _ in range(64):  # heterogeneous transitions: the per-row losses differ a lot
        buffer.add(
            rng.standard_normal(OBS).astype(np.float32) * rng.uniform(0.1, 3.0),
            rng.uniform(-1, 1, ACT).astype(np.float32),
            0.0,
            rng.standard_normal(OBS).astype(np.float32) * rng.uniform(0.1, 3.0),
            False,
            False,
        )
    with torch.no_grad():
        every_row = icm_loss(
            icm.terms(
                torch.from_numpy(buffer.obs[:64]),
                torch.from_numpy(buffer.actions[:64]),
                torch.from_numpy(buffer.next_obs[:64]),
            ),
            0.2,
        )[0]
        full, sub = [], []
        for _ in range(4000):
            batch = buffer.sample(32)
            full.append(float(icm_loss(icm.terms(batch.obs, batch.actions, batch.next_obs), 0.2)[0]))
            head, _ = icm.split_terms(batch.obs, batch.actions, batch.next_obs, 8)
            sub.append(float(icm_loss(head, 0.2)[0]))
    full_a, sub_a = np.array(full), np.array(sub)
    stderr = sub_a.std(ddof=1) / math.sqrt(len(sub_a))
    assert stderr > 0
    # both estimate the loss over the buffer; the sub-batch one within 4 standard errors
    assert abs(sub_a.mean() - float(every_row)) < 4 * stderr
    assert abs(sub_a.mean() - full_a.mean()) < 4 * stderr
    assert sub_a.var() > full_a.var()  # fewer rows: the same mean, more variance


# ---- TD3 --------------------------------------------------------------------------------------


def test_td3_target_smoothing_clips_noise_and_action() -> None:
    mean = torch.tensor([[0.0, 0.9], [-0.95, 0.1]])
    eps = torch.tensor([[10.0, 1.0], [-10.0, -0.5]])
    out = td3_smoothed_action(mean, eps, noise_std=0.2, noise_clip=0.5)
    # noise: clip(0.2·ε, ±0.5) = [[0.5, 0.2], [-0.5, -0.1]]; then clip(μ + noise, ±1)
    np.testing.assert_allclose(out.numpy(), [[0.5, 1.0], [-1.0, 0.0]], atol=1e-6)


def test_td3_target_and_importance_weighted_critic_loss_by_hand() -> None:
    q_next = torch.tensor([[1.0, 4.0], [2.0, 3.0]])  # (n, B): the min over the critics is [1, 3]
    y = td3_target(torch.tensor([0.5, -1.0]), torch.tensor([0.0, 1.0]), torch.tensor([0.81, 0.81]), q_next)
    np.testing.assert_allclose(y.numpy(), [0.5 + 0.81 * 1.0, -1.0], atol=1e-6)  # terminal: r alone
    q = torch.tensor([[2.31, -1.0], [1.31, 1.0]])
    loss, td = td3_critic_loss(q, y, weights=torch.tensor([0.5, 2.0]))
    np.testing.assert_allclose(td.numpy(), [[1.0, 0.0], [0.0, 2.0]], atol=1e-6)
    # Σ_i ½·mean_B w·δ²: ½·(0.5·1 + 2·0)/2 + ½·(0.5·0 + 2·4)/2 = 0.125 + 2
    assert float(loss) == pytest.approx(2.125, abs=1e-6)


def test_td3_actor_loss_adds_the_preactivation_penalty_only_when_set() -> None:
    q1_pi, preact = torch.tensor([1.0, 3.0]), torch.tensor([[2.0, 0.0], [0.0, -2.0]])
    assert float(td3_actor_loss(q1_pi, preact, 0.0)) == pytest.approx(-2.0)
    assert float(td3_actor_loss(q1_pi, preact, 0.1)) == pytest.approx(-2.0 + 0.1 * 8 / 4)


@pytest.mark.parametrize(("preact_penalty", "layer_norm"), [(0.0, False), (0.5, False), (0.0, True)])
def test_td3_update_matches_hand_computation(preact_penalty: float, layer_norm: bool) -> None:
    torch.manual_seed(3)
    cfg = TD3Config(
        actor_hidden=(4,),
        critic_hidden=(4,),
        batch_size=B,
        buffer_size=10,
        gamma=0.9,
        target_noise=0.3,
        target_noise_clip=0.4,
        policy_delay=1,
        actor_preact_penalty=preact_penalty,
        layer_norm=layer_norm,
    )
    agent = TD3(cfg, OBS, ACT, seed=1)
    batch = _batch(3)
    actor_t, critic0, critic_t = (
        np_params(agent.actor_target),
        np_params(agent.critic),
        np_params(agent.critic_target),
    )
    actor0 = np_params(agent.actor)
    gen = torch.Generator()
    gen.set_state(agent.generator.get_state())
    eps = _np(torch.randn(B, ACT, generator=gen))
    metrics = agent.update(batch, 0)

    nobs, obs = _np(batch.next_obs), _np(batch.obs)
    ln = layer_norm
    a_next = np.clip(np.tanh(mlp_np(actor_t, "net.", nobs, 2, ln)) + np.clip(0.3 * eps, -0.4, 0.4), -1, 1)
    q_next = critic_np(critic_t, nobs, a_next, 2, ln).min(0)
    y = _np(batch.rewards) + (1 - _np(batch.terminated)) * 0.9 * q_next
    q = critic_np(critic0, obs, _np(batch.actions), 2, ln)
    np.testing.assert_allclose(
        float(metrics["losses/qf"]),
        sum(0.5 * np.mean((q[k] - y) ** 2) for k in range(2)),
        rtol=1e-5,
        atol=1e-6,
    )
    u = mlp_np(actor0, "net.", obs, 2, ln)  # the actions before tanh
    q1_pi = critic_np(np_params(agent.critic), obs, np.tanh(u), 2, ln)[0]
    expected = -q1_pi.mean() + preact_penalty * np.mean(u**2)
    np.testing.assert_allclose(float(metrics["losses/actor"]), expected, rtol=1e-5, atol=1e-6)


def test_td3_policy_delay() -> None:
    agent = TD3(TD3Config(batch_size=B, buffer_size=10, policy_delay=2), OBS, ACT, seed=0)
    assert "losses/actor" not in agent.update(_batch(), 0)
    assert "losses/actor" in agent.update(_batch(), 1)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_nan_guard_names_the_loss_for_scalars_and_tensors(bad: float) -> None:
    check_finite("losses/qf", torch.tensor(1.5), 7)  # a finite scalar passes
    check_finite("losses/qf", torch.tensor([1.0, -2.0]), 7)
    for value in (torch.tensor(bad), torch.tensor([0.0, bad])):
        with pytest.raises(TrainingError, match=r"non-finite loss 'losses/qf'.*gradient update 7"):
            check_finite("losses/qf", value, 7)
