"""TD3 (Fujimoto et al. 2018) with the ITD3-CLN options: the channel-based convolutional
laser network (``cln``), n-step returns and prioritized replay (the buffer's job).

One gradient update, in order (as in CleanRL's ``td3_continuous_action.py``):

1. target-policy smoothing: ã' = clip(μ̄(s') + clip(σ̃·ε, -c, c), -1, 1), ε ~ N(0, 1);
2. critics: y = r + (1 - d)·γ^k·min_i Q̄_i(s', ã') (clipped double Q); loss
   Σ_i ½·mean_B w·(Q_i - y)² (w: importance weights, 1 without prioritized replay);
   new priorities |δ|, averaged over the critics;
3. every ``policy_delay`` updates: actor loss -mean_B Q_1(s, μ(s)) (+ an optional penalty on
   the pre-tanh action), then Polyak targets of critics and actor.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from prsa_cli.agents.base import check_finite, obs_tensor, polyak_update
from prsa_cli.agents.buffer import (
    PrioritizedReplayBuffer,
    ReplayBatch,
    ReplayBuffer,
    rng_state,
    set_rng_state,
)
from prsa_cli.agents.config import TD3Config
from prsa_cli.agents.networks import DeterministicActor, EnsembleCritic, frozen, make_encoder
from prsa_cli.agents.optim import adam, load_adam_state

# ---- the losses, as pure functions (unit-tested against hand computations) --------------


def td3_smoothed_action(next_mean: Tensor, eps: Tensor, noise_std: float, noise_clip: float) -> Tensor:
    """ã' = clip(μ̄(s') + clip(σ̃·ε, -c, c), -1, 1) with ε standard normal (TD3 eq. 14)."""
    noise = (noise_std * eps).clamp(-noise_clip, noise_clip)
    return (next_mean + noise).clamp(-1.0, 1.0)


def td3_target(reward: Tensor, terminated: Tensor, discount: Tensor, q_next: Tensor) -> Tensor:
    """y = r + (1 - d)·γ^k·min_i Q̄_i(s', ã'), clipped double Q-learning (TD3 section 4.2);
    ``q_next`` is (n, B)."""
    return reward + (1.0 - terminated) * discount * q_next.min(dim=0).values


def td3_critic_loss(q: Tensor, target: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """(Σ_i ½·mean_B w·(Q_i(s, a) - y)², δ = Q - y): ``q`` is (n, B), ``weights`` the
    importance weights w of prioritized replay (all 1 for uniform replay)."""
    td = q - target.unsqueeze(0)
    return 0.5 * (weights * td.pow(2)).mean(dim=1).sum(), td


def td3_actor_loss(q1_pi: Tensor, preact: Tensor, preact_penalty: float) -> Tensor:
    """-mean_B Q_1(s, μ(s)) (TD3's deterministic policy gradient), plus c·mean u² on the
    pre-tanh action u when c > 0: it keeps tanh out of saturation, where its gradient dies."""
    loss = -q1_pi.mean()
    if preact_penalty > 0:
        loss = loss + preact_penalty * preact.pow(2).mean()
    return loss


class TD3:
    """TD3 / ITD3-CLN. Acts on [-1, 1]^A with Gaussian exploration noise."""

    def __init__(self, config: TD3Config, obs_dim: int, act_dim: int, seed: int) -> None:
        self.config = c = config
        self.obs_dim, self.act_dim = obs_dim, act_dim
        enc: dict[str, Any] = {
            "cln": c.cln,
            "cln_channels": c.cln_channels,
            "cln_kernel": c.cln_kernel,
            "cln_stride": c.cln_stride,
            "lidar_slice": c.lidar_slice,
        }
        self.actor = DeterministicActor(
            obs_dim, act_dim, c.actor_hidden, make_encoder(1, obs_dim, **enc), c.layer_norm
        )
        self.critic = EnsembleCritic(
            obs_dim, act_dim, c.critic_hidden, make_encoder(2, obs_dim, **enc), layer_norm=c.layer_norm
        )
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = adam([(self.actor.parameters(), c.lr_actor)])
        self.critic_opt = adam([(self.critic.parameters(), c.lr_critic)])
        self.generator = torch.Generator().manual_seed(seed)  # target smoothing noise
        self.noise_rng = np.random.default_rng([seed, 1])  # exploration noise (own stream)

    @torch.inference_mode()
    def act(self, obs: NDArray[Any], deterministic: bool = False) -> NDArray[np.float32]:
        action = self.actor(obs_tensor(obs))[0].numpy()
        if not deterministic and self.config.exploration_noise > 0:
            action = action + self.noise_rng.normal(0.0, self.config.exploration_noise, self.act_dim)
        out: NDArray[np.float32] = np.clip(action, -1.0, 1.0).astype(np.float32)
        return out

    def make_buffer(self, capacity: int, seed: int) -> ReplayBuffer:
        """n-step transitions, uniform or (``prioritized``) proportional replay."""
        c = self.config
        if not c.prioritized:
            return ReplayBuffer(self.obs_dim, self.act_dim, capacity, seed, c.n_step, c.gamma)
        buffer = PrioritizedReplayBuffer(
            self.obs_dim, self.act_dim, capacity, seed, c.n_step, c.gamma, c.per_alpha, c.per_eps
        )
        buffer.beta = c.per_beta
        return buffer

    def learn(self, buffer: ReplayBuffer, update_index: int) -> dict[str, Tensor]:
        """Prioritized replay: β annealed linearly from ``per_beta`` to 1 over ``per_beta_steps``
        updates, and each sampled row's priority set to its new |δ| (mean over both critics)."""
        c = self.config
        if isinstance(buffer, PrioritizedReplayBuffer):
            buffer.beta = c.per_beta + min(1.0, update_index / c.per_beta_steps) * (1.0 - c.per_beta)
        batch = buffer.sample(c.batch_size)
        metrics, td_abs = self._update(batch, update_index)
        buffer.update_priorities(batch.indices, td_abs)  # a no-op for uniform replay
        return metrics

    def update(self, batch: ReplayBatch, update_index: int) -> dict[str, Tensor]:
        return self._update(batch, update_index)[0]

    def _update(self, batch: ReplayBatch, update_index: int) -> tuple[dict[str, Tensor], Tensor]:
        """One gradient update; also returns |δ| per sample, averaged over the critics."""
        c = self.config
        with torch.no_grad():
            eps = torch.randn(batch.actions.shape, generator=self.generator)
            next_action = td3_smoothed_action(
                self.actor_target(batch.next_obs), eps, c.target_noise, c.target_noise_clip
            )
            q_next = self.critic_target(batch.next_obs, next_action)
            target = td3_target(batch.rewards, batch.terminated, batch.discounts, q_next)

        q = self.critic(batch.obs, batch.actions)
        loss_q, td = td3_critic_loss(q, target, batch.weights)
        check_finite("losses/qf", loss_q, update_index)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()  # type: ignore[no-untyped-call]
        self.critic_opt.step()
        metrics: dict[str, Tensor] = {"losses/qf": loss_q.detach(), "charts/q_mean": q.detach().mean()}

        if (update_index + 1) % c.policy_delay == 0:  # delayed policy updates: every d-th update
            preact = self.actor.preactivation(batch.obs)
            with frozen(self.critic):  # Q_1 alone (TD3), and no critic weight gradients
                q1_pi = self.critic(batch.obs, torch.tanh(preact), members=1)[0]
            loss_pi = td3_actor_loss(q1_pi, preact, c.actor_preact_penalty)
            check_finite("losses/actor", loss_pi, update_index)
            self.actor_opt.zero_grad(set_to_none=True)
            loss_pi.backward()  # type: ignore[no-untyped-call]
            self.actor_opt.step()
            polyak_update(self.critic_target, self.critic, c.tau)
            polyak_update(self.actor_target, self.actor, c.tau)
            metrics["losses/actor"] = loss_pi.detach()
        return metrics, td.detach().abs().mean(dim=0)

    @property
    def modules(self) -> dict[str, nn.Module]:
        return {
            "actor": self.actor,
            "critic": self.critic,
            "actor_target": self.actor_target,
            "critic_target": self.critic_target,
        }

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {name: m.state_dict() for name, m in self.modules.items()}
        state |= {
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "generator": self.generator.get_state(),
            "noise_rng": rng_state(self.noise_rng),
        }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name, module in self.modules.items():
            module.load_state_dict(state[name])
        load_adam_state(self.actor_opt, state["actor_opt"])
        load_adam_state(self.critic_opt, state["critic_opt"])
        self.generator.set_state(state["generator"])
        set_rng_state(self.noise_rng, state["noise_rng"])
        # an older checkpoint also holds "updates_done": the trainer's update count, which it keeps too
