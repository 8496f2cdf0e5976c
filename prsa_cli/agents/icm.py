"""Intrinsic Curiosity Module (Pathak et al. 2017; paper section 4.3, eqs. 20-23, and 4.4).

Architecture (paper section 4.4):

* feature network φ: s → 512 → 256 → 64 (ReLU between layers; φ itself is linear);
* inverse model: concat(φ_t, φ_{t+1}) → 256 → |A|, tanh output (â_t ∈ [-1, 1]^A);
* forward model: concat(φ_t, a_t) → 128 → 64 (φ̂_{t+1}).

Losses, per sample, then averaged over the batch:

* L_IM = ½‖a_t - â_t‖² (eq. 20), trains the feature and inverse networks;
* L_FM = ½‖φ_{t+1} - φ̂_{t+1}‖² (eq. 21), trains the forward model only: its inputs
  and target features are detached, so eq. 23's min over ψ_F does not move φ (our
  reading; it also rules out the trivial φ ≡ 0 solution of the forward loss);
* r_in = λ/2·‖φ_{t+1} - φ̂_{t+1}‖² = λ·L_FM per sample (eq. 22);
* the ICM minimises σ·L_FM + (1 - σ)·L_IM (eq. 23).

Sub-batched losses (a documented deviation for speed, ``icm_batch_size``): r_in is computed
for every row of the batch, but the ICM's losses and gradient step use the first k rows
(the other rows run forward only, without autograd). The replay batch is B i.i.d. uniform
draws from the buffer, so its first k rows are k i.i.d. uniform draws too: the sub-batch
loss is an unbiased estimate of the same expected loss (and its gradient of the same
gradient), with more variance.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import Tensor, nn

from prsa_cli.agents.networks import mlp


class ICMTerms(NamedTuple):
    forward_error: Tensor  # (B,) ½‖φ_{t+1} - φ̂_{t+1}‖², eq. (21) per sample
    inverse_error: Tensor  # (B,) ½‖a_t - â_t‖², eq. (20) per sample


class ICM(nn.Module):
    """The three ICM networks and their per-sample errors."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        feature_hidden: Sequence[int] = (512, 256),
        feature_dim: int = 64,
        inverse_hidden: int = 256,
        forward_hidden: int = 128,
    ) -> None:
        super().__init__()
        self.feature = mlp(obs_dim, feature_hidden, feature_dim)
        self.inverse = mlp(2 * feature_dim, [inverse_hidden], act_dim)
        self.forward_model = mlp(feature_dim + act_dim, [forward_hidden], feature_dim)

    def terms(self, obs: Tensor, act: Tensor, next_obs: Tensor) -> ICMTerms:
        """Per-sample forward and inverse errors; one feature pass for both states."""
        phi_t, phi_next = self.feature(torch.cat([obs, next_obs], dim=0)).chunk(2, dim=0)
        act_hat = torch.tanh(self.inverse(torch.cat([phi_t, phi_next], dim=1)))
        inverse_error = 0.5 * (act - act_hat).pow(2).sum(dim=1)  # eq. (20)
        return ICMTerms(self._forward_error(phi_t, act, phi_next), inverse_error)

    def forward_error(self, obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
        """Per-sample forward error alone (what r_in needs): the inverse model is not run."""
        phi_t, phi_next = self.feature(torch.cat([obs, next_obs], dim=0)).chunk(2, dim=0)
        return self._forward_error(phi_t, act, phi_next)

    def _forward_error(self, phi_t: Tensor, act: Tensor, phi_next: Tensor) -> Tensor:
        phi_next_hat: Tensor = self.forward_model(torch.cat([phi_t.detach(), act], dim=1))
        return 0.5 * (phi_next.detach() - phi_next_hat).pow(2).sum(dim=1)  # eq. (21)

    def split_terms(self, obs: Tensor, act: Tensor, next_obs: Tensor, k: int) -> tuple[ICMTerms, Tensor]:
        """The errors of the first ``k`` rows (with grad, for the losses) and the detached
        forward error of every row (for r_in), with one forward pass per row.

        The first k rows of a uniform replay batch are themselves k i.i.d. uniform draws
        from the buffer, so losses on them are unbiased estimates of the full-batch losses.
        """
        head = self.terms(obs[:k], act[:k], next_obs[:k])
        with torch.no_grad():
            rest = self.forward_error(obs[k:], act[k:], next_obs[k:])
        return head, torch.cat([head.forward_error.detach(), rest])


def icm_loss(terms: ICMTerms, sigma: float) -> tuple[Tensor, Tensor, Tensor]:
    """(σ·L_FM + (1-σ)·L_IM, L_FM, L_IM), batch means (eq. 23)."""
    l_fm, l_im = terms.forward_error.mean(), terms.inverse_error.mean()
    return sigma * l_fm + (1.0 - sigma) * l_im, l_fm, l_im


def intrinsic_reward(terms: ICMTerms, lam: float) -> Tensor:
    """r_in = λ/2·‖φ_{t+1} - φ̂_{t+1}‖² (eq. 22), detached, shape (B,)."""
    return lam * terms.forward_error.detach()
