"""Soft Actor-Critic (paper section 3.3, eqs. 4-7) and IRSAC = SAC + ICM (Algorithm 1).

One gradient update, in order (Algorithm 1 of the paper is not printed; this is the
standard loop, as in CleanRL's ``sac_continuous_action.py``):

1. IRSAC only: r_in from the *current* ICM (no grad) on the batch, then one ICM step
   (its losses estimated on the first ``icm_batch_size`` rows, see ``ICM.split_terms``);
   with ``intrinsic_at="collection"`` (a documented deviation) r_in is instead the one
   stored with each transition, from the ICM as it was when the transition was stored
   (``SAC._store_intrinsic``), and only the ICM step's rows run the ICM;
2. critics: target Q̄ = r + (1-d)·γ·(min_i Q̄_i(s', ã') - α·log π(ã'|s')), eq. (6), with
   r = r_ex (+ r_in); loss ½·mean (Q_i - Q̄)², eq. (5), summed over both critics;
3. actor: mean(α·log π(ã|s) - min_i Q_i(s, ã)), eq. (7), through the updated critics;
   temperature: -mean(log α · (log π(ã|s) + H̄)) with H̄ = -|A| (automatic entropy tuning);
4. targets: ξ̄ ← (1-τ)·ξ̄ + τ·ξ.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from prsa_cli.agents.base import check_finite, obs_tensor, polyak_update
from prsa_cli.agents.buffer import IntrinsicReplayBuffer, ReplayBatch, ReplayBuffer
from prsa_cli.agents.config import IRSACConfig, SACConfig
from prsa_cli.agents.icm import ICM, icm_loss, intrinsic_reward
from prsa_cli.agents.networks import EnsembleCritic, SquashedGaussianActor, frozen, make_encoder
from prsa_cli.agents.optim import adam

# ---- the losses, as pure functions (unit-tested against hand computations) --------------


def sac_critic_target(
    reward: Tensor, terminated: Tensor, discount: Tensor, q_next: Tensor, next_log_prob: Tensor, alpha: Tensor
) -> Tensor:
    """Q̄(s, a) = r + (1 - d)·γ·(min_i Q̄_i(s', ã') - α·log π(ã'|s')), eq. (6).

    ``q_next`` is (n, B) from the target critics; ``discount`` is γ (γ^k for n-step).
    """
    soft_value = q_next.min(dim=0).values - alpha * next_log_prob
    return reward + (1.0 - terminated) * discount * soft_value


def sac_critic_loss(q: Tensor, target: Tensor) -> Tensor:
    """Σ_i ½·mean_B (Q_i(s, a) - Q̄(s, a))², eq. (5) for each critic, summed."""
    return 0.5 * (q - target.unsqueeze(0)).pow(2).mean(dim=1).sum()


def sac_actor_loss(log_prob: Tensor, min_q_pi: Tensor, alpha: Tensor) -> Tensor:
    """mean_B (α·log π(ã|s) - min_i Q_i(s, ã)), eq. (7); ``min_q_pi`` is (B,)."""
    return (alpha * log_prob - min_q_pi).mean()


def sac_alpha_loss(log_alpha: Tensor, log_prob: Tensor, target_entropy: float) -> Tensor:
    """-mean_B log α·(log π(ã|s) + H̄) (Haarnoja et al. 2018b, eq. 18); ``log_prob`` detached."""
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()


class SAC:
    """SAC, and IRSAC when given an :class:`IRSACConfig`. Acts on [-1, 1]^A."""

    def __init__(self, config: SACConfig | IRSACConfig, obs_dim: int, act_dim: int, seed: int) -> None:
        self.config = config
        self.obs_dim, self.act_dim = obs_dim, act_dim
        c = config
        encoder_kw: dict[str, Any] = {
            "ipaprec": c.ipaprec,
            "ipaprec_alpha_init": c.ipaprec_alpha_init,
            "lidar_slice": c.lidar_slice,
        }
        self.actor = SquashedGaussianActor(
            obs_dim, act_dim, c.actor_hidden, make_encoder(1, obs_dim, **encoder_kw)
        )
        self.critic = EnsembleCritic(
            obs_dim, act_dim, c.critic_hidden, make_encoder(2, obs_dim, **encoder_kw)
        )
        self.critic_target = EnsembleCritic(
            obs_dim, act_dim, c.critic_hidden, make_encoder(2, obs_dim, **encoder_kw)
        )
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(c.alpha_init)), requires_grad=c.autotune_alpha)
        self.target_entropy = float(-act_dim if c.target_entropy is None else c.target_entropy)

        self.critic_opt = adam([(self.critic.parameters(), c.lr_critic)])
        # actor and temperature share one optimizer (two groups, one fused step): their
        # losses touch disjoint parameters, so this equals two separate Adam steps.
        actor_groups: list[tuple[Iterable[nn.Parameter], float]] = [(self.actor.parameters(), c.lr_actor)]
        if c.autotune_alpha:
            actor_groups.append(([self.log_alpha], c.lr_alpha))
        self.actor_opt = adam(actor_groups)

        self.icm: ICM | None = None
        self.icm_opt: torch.optim.Adam | None = None
        if isinstance(c, IRSACConfig):
            self.icm = ICM(
                obs_dim,
                act_dim,
                c.icm_feature_hidden,
                c.icm_feature_dim,
                c.icm_inverse_hidden,
                c.icm_forward_hidden,
            )
            self.icm_opt = adam([(self.icm.parameters(), c.lr_icm)])

        self.generator = torch.Generator().manual_seed(seed)  # all policy noise comes from here

    # ---- acting ----------------------------------------------------------------------

    @torch.inference_mode()
    def act(self, obs: NDArray[Any], deterministic: bool = False) -> NDArray[np.float32]:
        o = obs_tensor(obs)
        action = self.actor.mean_action(o) if deterministic else self.actor.sample_action(o, self._noise(1))
        return action[0].numpy().astype(np.float32, copy=False)

    def _noise(self, batch: int) -> Tensor:
        return torch.randn(batch, self.act_dim, generator=self.generator)

    # ---- learning --------------------------------------------------------------------

    @property
    def intrinsic_at_collection(self) -> bool:
        """IRSAC with r_in stored per transition (``intrinsic_at="collection"``)."""
        return isinstance(self.config, IRSACConfig) and self.config.intrinsic_at == "collection"

    def make_buffer(self, capacity: int, seed: int) -> ReplayBuffer:
        """Uniform replay of one-step transitions (with a column of r_in at collection)."""
        if self.intrinsic_at_collection:
            return IntrinsicReplayBuffer(self.obs_dim, self.act_dim, capacity, seed, self.config.gamma)
        return ReplayBuffer(self.obs_dim, self.act_dim, capacity, seed, 1, self.config.gamma)

    def learn(self, buffer: ReplayBuffer, update_index: int) -> dict[str, Tensor]:
        if self.intrinsic_at_collection:
            if not isinstance(buffer, IntrinsicReplayBuffer):
                raise TypeError("intrinsic_at='collection' learns from make_buffer's IntrinsicReplayBuffer")
            self._store_intrinsic(buffer)
        return self.update(buffer.sample(self.config.batch_size), update_index)

    @torch.no_grad()
    def _store_intrinsic(self, buffer: IntrinsicReplayBuffer) -> None:
        """r_in = λ/2·‖φ̂' - φ'‖² (eq. 22) of the transitions stored since the last update, in
        one forward pass. The ICM changes only in updates, so this is the ICM as it was when
        each of them was stored."""
        assert isinstance(self.config, IRSACConfig) and self.icm is not None
        rows = buffer.unscored_rows()
        if rows.size == 0:
            return
        forward_error = self.icm.forward_error(
            torch.from_numpy(buffer.obs[rows]),
            torch.from_numpy(buffer.actions[rows]),
            torch.from_numpy(buffer.next_obs[rows]),
        )
        buffer.store_intrinsic(rows, (self.config.icm_lambda * forward_error).numpy())

    def update(self, batch: ReplayBatch, update_index: int) -> dict[str, Tensor]:
        """One gradient update (the module docstring's steps 1-4); returns its metrics."""
        metrics: dict[str, Tensor] = {}
        reward = batch.rewards
        if self.icm is not None:
            r_in, metrics = self._icm_step(batch, update_index)
            reward = reward + r_in  # r_t = r_in + r_ex enters the critic target
        alpha = self.log_alpha.detach().exp()
        q, loss_q = self._critic_step(batch, reward, alpha, update_index)
        loss_pi, log_prob, alpha_metrics = self._actor_step(batch, alpha, update_index)
        polyak_update(self.critic_target, self.critic, self.config.tau)
        metrics |= alpha_metrics
        metrics |= {
            "losses/qf": loss_q.detach(),
            "losses/actor": loss_pi.detach(),
            "charts/alpha": alpha,
            "charts/q_mean": q.detach().mean(),
            "charts/entropy": -log_prob.detach().mean(),
        }
        return metrics

    def _icm_step(self, batch: ReplayBatch, update_index: int) -> tuple[Tensor, dict[str, Tensor]]:
        """Step 1: r_in from the ICM before its step (eq. 22), or as stored at collection, then
        one ICM step (eq. 23)."""
        c, icm, opt = self.config, self.icm, self.icm_opt
        assert isinstance(c, IRSACConfig) and icm is not None and opt is not None
        B = batch.obs.shape[0]
        k = min(c.icm_batch_size or B, B)
        if c.intrinsic_at == "collection":  # r_in stored with each row; the ICM runs on its k rows only
            if batch.intrinsic_rewards is None:
                raise ValueError("intrinsic_at='collection' needs batches with intrinsic_rewards")
            r_in = batch.intrinsic_rewards
            terms = icm.terms(batch.obs[:k], batch.actions[:k], batch.next_obs[:k])
        elif k == B:  # one pass: the detached forward error of the loss pass is r_in / λ
            terms = icm.terms(batch.obs, batch.actions, batch.next_obs)
            r_in = intrinsic_reward(terms, c.icm_lambda)
        else:  # r_in for every row; the losses on the first k rows (ICM.split_terms)
            terms, forward_error = icm.split_terms(batch.obs, batch.actions, batch.next_obs, k)
            r_in = c.icm_lambda * forward_error
        loss_icm, l_fm, l_im = icm_loss(terms, c.icm_sigma)
        check_finite("losses/icm", loss_icm, update_index)
        opt.zero_grad(set_to_none=True)
        loss_icm.backward()  # type: ignore[no-untyped-call]
        opt.step()
        return r_in, {
            "losses/icm": loss_icm.detach(),
            "losses/icm_forward": l_fm.detach(),
            "losses/icm_inverse": l_im.detach(),
            "charts/intrinsic_reward": r_in.mean(),
        }

    def _critic_step(
        self, batch: ReplayBatch, reward: Tensor, alpha: Tensor, update_index: int
    ) -> tuple[Tensor, Tensor]:
        """Step 2: the soft target (eq. 6) and one step on the critics' loss (eq. 5)."""
        with torch.no_grad():
            next_action, next_log_prob = self.actor(batch.next_obs, self._noise(batch.obs.shape[0]))
            q_next = self.critic_target(batch.next_obs, next_action)
            target = sac_critic_target(
                reward, batch.terminated, batch.discounts, q_next, next_log_prob, alpha
            )
        q = self.critic(batch.obs, batch.actions)
        loss_q = sac_critic_loss(q, target)
        check_finite("losses/qf", loss_q, update_index)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()  # type: ignore[no-untyped-call]
        self.critic_opt.step()
        return q, loss_q

    def _actor_step(
        self, batch: ReplayBatch, alpha: Tensor, update_index: int
    ) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        """Step 3: one step on the actor's loss (eq. 7) through the updated critics, and on
        the temperature's (automatic entropy tuning) in the same optimizer step."""
        action, log_prob = self.actor(batch.obs, self._noise(batch.obs.shape[0]))
        with frozen(self.critic):  # the loss reaches the action only: no critic weight gradients
            min_q_pi = self.critic(batch.obs, action).min(dim=0).values
        loss_pi = sac_actor_loss(log_prob, min_q_pi, alpha)
        check_finite("losses/actor", loss_pi, update_index)
        loss, metrics = loss_pi, {}
        if self.config.autotune_alpha:
            loss_alpha = sac_alpha_loss(self.log_alpha, log_prob, self.target_entropy)
            check_finite("losses/alpha", loss_alpha, update_index)
            loss = loss + loss_alpha
            metrics["losses/alpha"] = loss_alpha.detach()
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        self.actor_opt.step()
        return loss_pi, log_prob, metrics

    # ---- checkpointing ---------------------------------------------------------------

    @property
    def modules(self) -> dict[str, nn.Module]:
        mods: dict[str, nn.Module] = {
            "actor": self.actor,
            "critic": self.critic,
            "critic_target": self.critic_target,
        }
        if self.icm is not None:
            mods["icm"] = self.icm
        return mods

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {name: m.state_dict() for name, m in self.modules.items()}
        state["log_alpha"] = self.log_alpha.detach().clone()
        state["critic_opt"] = self.critic_opt.state_dict()
        state["actor_opt"] = self.actor_opt.state_dict()
        if self.icm_opt is not None:
            state["icm_opt"] = self.icm_opt.state_dict()
        state["generator"] = self.generator.get_state()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name, module in self.modules.items():
            module.load_state_dict(state[name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        if self.icm_opt is not None:
            self.icm_opt.load_state_dict(state["icm_opt"])
        self.generator.set_state(state["generator"])
