"""S seeds of SAC or IRSAC updated as one batched ensemble (issue 35's lever).

Every network kind stacks its members on a leading axis and runs each layer as one
``torch.baddbmm`` over (members, B, ·): the S actors (member k at index k), the 2·S critics
and their targets (member k's twin critics at 2k and 2k + 1), the S temperatures
(``log_alpha`` of shape (S,)) and, for IRSAC, the S ICMs (feature, inverse and forward
networks). One fused Adam per network kind steps the stacked weights.

Each member keeps what makes it a run of its own seed:

* its own replay batch (the caller samples each member's own buffer);
* its own noise, drawn from its own ``torch.Generator`` in the order ``SAC`` draws it
  (the target's noise, then the actor step's; one (1, A) draw per action);
* its own losses: every loss is a vector of S per-member scalars, and what is
  back-propagated is their sum, whose gradient is exactly 1 for each member, so no
  member's gradient depends on another's.

The update is the one of ``sac.py`` (its loss functions, in its order: ICM, critics,
actor and temperature, targets). :meth:`SeedEnsemble.from_agents` copies S ``SAC`` agents
in (weights, Adam moments, generators) and :meth:`SeedEnsemble.store` copies each member
back into a ``SAC``, so a member is saved, evaluated and resumed as a ``SAC`` checkpoint.

Determinism (measured in ``tests/agents/test_seed_ensemble.py`` and
``docs/agents/seed-ensemble.md``): member k's weights after any number of updates are bit
for bit those of an ensemble of that seed alone (S = 1), whatever S and whichever seeds
share the ensemble; against a plain ``SAC`` agent of the same seed they agree to float32
rounding only (a different matmul kernel for the actor), so the ensemble is a code path of
its own, the one every seed of a run group must use, alone or not.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from itertools import pairwise
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from prsa_cli.agents.buffer import ReplayBatch, ReplayBuffer
from prsa_cli.agents.config import IRSACConfig, SACConfig
from prsa_cli.agents.networks import LOG_STD_MAX, LOG_STD_MIN, EnsembleLinear, frozen, squashed_gaussian
from prsa_cli.agents.optim import adam
from prsa_cli.agents.sac import SAC, sac_critic_target
from prsa_cli.errors import InputError, TrainingError

ToSAC = Callable[[Tensor], Tensor]  # a member's alias (or its Adam moment) in SAC's shape


class EnsembleMLP(nn.Module):
    """``n`` MLPs (``Linear-ReLU`` stacks ending in a plain ``Linear``): (n, B, in) → (n, B, out)."""

    def __init__(self, n: int, widths: Sequence[int]) -> None:
        super().__init__()
        self.layers = nn.ModuleList(EnsembleLinear(n, a, b) for a, b in pairwise(widths))

    def forward(self, x: Tensor) -> Tensor:
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < last:
                x = torch.relu_(x)  # in place on a fresh baddbmm output (networks.py)
        return x


class EnsembleICM(nn.Module):
    """S ICMs (``icm.py``'s networks and errors, eqs. 20-22), each member on its own rows."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, c: IRSACConfig) -> None:
        super().__init__()
        d = c.icm_feature_dim
        self.feature = EnsembleMLP(n, [obs_dim, *c.icm_feature_hidden, d])
        self.inverse = EnsembleMLP(n, [2 * d, c.icm_inverse_hidden, act_dim])
        self.forward_model = EnsembleMLP(n, [d + act_dim, c.icm_forward_hidden, d])

    def terms(self, obs: Tensor, act: Tensor, next_obs: Tensor) -> tuple[Tensor, Tensor]:
        """(forward error, inverse error), each (S, B); one feature pass for both states."""
        phi_t, phi_next = self.feature(torch.cat([obs, next_obs], dim=1)).chunk(2, dim=1)
        act_hat = torch.tanh(self.inverse(torch.cat([phi_t, phi_next], dim=-1)))
        inverse_error = 0.5 * (act - act_hat).pow(2).sum(dim=-1)  # eq. (20)
        return self._forward_error(phi_t, act, phi_next), inverse_error

    def forward_error(self, obs: Tensor, act: Tensor, next_obs: Tensor) -> Tensor:
        phi_t, phi_next = self.feature(torch.cat([obs, next_obs], dim=1)).chunk(2, dim=1)
        return self._forward_error(phi_t, act, phi_next)

    def _forward_error(self, phi_t: Tensor, act: Tensor, phi_next: Tensor) -> Tensor:
        phi_next_hat: Tensor = self.forward_model(torch.cat([phi_t.detach(), act], dim=-1))
        return 0.5 * (phi_next.detach() - phi_next_hat).pow(2).sum(dim=-1)  # eq. (21)


class Stacked:
    """A stacked parameter and its members' aliases: leaf parameters that are views of its
    storage, in the shape ``SAC`` holds them (``per`` = 2 for twin critics: member k is rows
    2k, 2k + 1). Autograd runs on the stacked tensor; the optimizer and the Polyak average
    act on the aliases, one tensor per member, so their elementwise kernels split each
    member into vector and scalar parts as they split an ensemble of that member alone
    (module docstring, "Determinism")."""

    def __init__(self, param: nn.Parameter, n: int, per: int = 1) -> None:
        self.param, self.per = param, per
        flat = param.detach()
        self.members = [
            nn.Parameter(
                flat[per * k : per * k + per] if per > 1 else flat[k], requires_grad=param.requires_grad
            )
            for k in range(n)
        ]

    def share_grad(self) -> None:
        """Hand the stacked gradient to the aliases (views, no copy) and clear it."""
        g, self.param.grad = self.param.grad, None
        for k, m in enumerate(self.members):
            m.grad = (
                None if g is None else (g[self.per * k : self.per * k + self.per] if self.per > 1 else g[k])
            )


def _stack(module: nn.Module, n: int, per: int = 1) -> list[Stacked]:
    return [Stacked(p, n, per) for p in module.parameters()]


def _identity(t: Tensor) -> Tensor:
    return t


def _linear_weight(t: Tensor) -> Tensor:
    return t.T  # a member's (in, out) → nn.Linear's (out, in)


def _linear_bias(t: Tensor) -> Tensor:
    return t[0]  # a member's (1, out) → (out,)


Pair = tuple[Tensor, Stacked, ToSAC]  # (the SAC agent's parameter, the ensemble's, the reshape)


def _mlp_pairs(sequential: nn.Module, stacked: list[Stacked]) -> list[Pair]:
    linears = [m for m in sequential.modules() if isinstance(m, nn.Linear)]
    out: list[Pair] = []
    for lin, w, b in zip(linears, stacked[0::2], stacked[1::2], strict=True):
        out += [(lin.weight, w, _linear_weight), (lin.bias, b, _linear_bias)]
    return out


def _copy_moments(
    state_a: Any, p_a: Tensor, state_e: Any, m: Tensor, to_sac: ToSAC, into_ensemble: bool
) -> None:
    """One parameter's Adam state (step, moments) between the agent's and the member's."""
    src, dst, key_dst = (state_a, state_e, m) if into_ensemble else (state_e, state_a, p_a)
    moments = src.get(p_a if into_ensemble else m)
    if not moments:
        dst.pop(key_dst, None)
        return
    if into_ensemble:
        dst[m] = {"step": moments["step"].clone()}
        for key in ("exp_avg", "exp_avg_sq"):
            dst[m][key] = torch.zeros_like(m)
            to_sac(dst[m][key]).copy_(moments[key])
    else:
        dst[p_a] = {"step": moments["step"].clone()}
        for key in ("exp_avg", "exp_avg_sq"):
            dst[p_a][key] = to_sac(moments[key]).clone(memory_format=torch.contiguous_format)


class SeedEnsemble:
    """S members of SAC (or IRSAC) with one config, updated together. Acts on [-1, 1]^A."""

    def __init__(self, config: SACConfig | IRSACConfig, obs_dim: int, act_dim: int, n_members: int) -> None:
        c, S = config, n_members
        if S < 1:
            raise InputError(f"a seed ensemble needs at least one member, got {S}")
        if c.ipaprec:
            raise InputError(
                "the seed ensemble has no IPAPRec input layer yet: train ipaprec=true seeds apart"
            )
        if isinstance(c, IRSACConfig) and c.intrinsic_at != "update":
            raise InputError("the seed ensemble computes r_in at the update only (intrinsic_at='update')")
        self.config, self.obs_dim, self.act_dim, self.n = c, obs_dim, act_dim, S
        self.actor = EnsembleMLP(S, [obs_dim, *c.actor_hidden, 2 * act_dim])
        self.critic = EnsembleMLP(2 * S, [obs_dim + act_dim, *c.critic_hidden, 1])
        self.critic_target = EnsembleMLP(2 * S, [obs_dim + act_dim, *c.critic_hidden, 1])
        self.critic_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(S), requires_grad=c.autotune_alpha)
        self.target_entropy = float(-act_dim if c.target_entropy is None else c.target_entropy)
        self.stacked: dict[str, list[Stacked]] = {
            "actor": _stack(self.actor, S),
            "critic": _stack(self.critic, S, 2),
            "critic_target": _stack(self.critic_target, S, 2),
            "log_alpha": [Stacked(self.log_alpha, S)],
        }
        self.critic_opt = adam([(self._members("critic"), c.lr_critic)])
        actor_groups: list[tuple[Iterable[nn.Parameter], float]] = [(self._members("actor"), c.lr_actor)]
        if c.autotune_alpha:
            actor_groups.append((self._members("log_alpha"), c.lr_alpha))
        self.actor_opt = adam(actor_groups)
        self.icm: EnsembleICM | None = None
        self.icm_opt: torch.optim.Adam | None = None
        if isinstance(c, IRSACConfig):
            self.icm = EnsembleICM(S, obs_dim, act_dim, c)
            self.stacked["icm"] = _stack(self.icm, S)
            self.icm_opt = adam([(self._members("icm"), c.lr_icm)])
        self.generators = [torch.Generator() for _ in range(S)]  # member k's noise
        self.seeds: list[int | None] = [None] * S  # the agents' seeds, for error messages

    def _members(self, kind: str) -> list[nn.Parameter]:
        """Every member's aliases of a network kind, member after member (SAC's order within)."""
        return [s.members[k] for k in range(self.n) for s in self.stacked[kind]]

    def _step(self, opt: torch.optim.Adam, *kinds: str) -> None:
        for kind in kinds:
            for s in self.stacked[kind]:
                s.share_grad()
        opt.step()
        opt.zero_grad(set_to_none=True)

    # ---- members in and out, as SAC agents ----------------------------------------------

    @classmethod
    def from_agents(cls, agents: Sequence[SAC], seeds: Sequence[int] | None = None) -> SeedEnsemble:
        """An ensemble whose member k is ``agents[k]``: its weights, Adam moments and generator."""
        c = agents[0].config
        for a in agents:
            if a.config != c or (a.obs_dim, a.act_dim) != (agents[0].obs_dim, agents[0].act_dim):
                raise InputError("the members of a seed ensemble must share one agent config and env")
        with torch.random.fork_rng(devices=[]):  # the initial weights are overwritten: leave torch's RNG
            ens = cls(c, agents[0].obs_dim, agents[0].act_dim, len(agents))
        if seeds is not None:
            ens.seeds = list(seeds)
        ens._copy(agents, into_ensemble=True)
        return ens

    def store(self, agents: Sequence[SAC]) -> None:
        """Copy member k into ``agents[k]`` (weights, Adam moments, generator): a ``SAC`` that
        saves, evaluates and resumes as that seed's own agent."""
        if len(agents) != self.n:
            raise InputError(f"store needs {self.n} agents, got {len(agents)}")
        self._copy(agents, into_ensemble=False)

    def _layout(self, agent: SAC) -> list[tuple[list[Pair], Any, Any]]:
        """(parameter pairs, the agent's optimizer, the ensemble's), each network kind."""
        st = self.stacked
        alpha: list[Pair] = [(agent.log_alpha, st["log_alpha"][0], _identity)]
        actor = _mlp_pairs(agent.actor.net, st["actor"]) + (alpha if self.config.autotune_alpha else [])
        groups: list[tuple[list[Pair], Any, Any]] = [
            (actor, agent.actor_opt, self.actor_opt),
            (
                [(p, q, _identity) for p, q in zip(agent.critic.parameters(), st["critic"], strict=True)],
                agent.critic_opt,
                self.critic_opt,
            ),
            (
                [
                    (p, q, _identity)
                    for p, q in zip(agent.critic_target.parameters(), st["critic_target"], strict=True)
                ],
                None,
                None,
            ),
        ]
        if not self.config.autotune_alpha:
            groups.append((alpha, None, None))
        if agent.icm is not None:
            icm = [
                *_mlp_pairs(agent.icm.feature, st["icm"][0:6]),
                *_mlp_pairs(agent.icm.inverse, st["icm"][6:10]),
                *_mlp_pairs(agent.icm.forward_model, st["icm"][10:14]),
            ]
            groups.append((icm, agent.icm_opt, self.icm_opt))
        return groups

    @torch.no_grad()
    def _copy(self, agents: Sequence[SAC], *, into_ensemble: bool) -> None:
        for k, agent in enumerate(agents):
            for pairs, opt_a, opt_e in self._layout(agent):
                for p_a, stacked, to_sac in pairs:
                    m = stacked.members[k]
                    if into_ensemble:
                        to_sac(m).copy_(p_a)
                    else:
                        p_a.copy_(to_sac(m))
                    if opt_a is not None:
                        _copy_moments(opt_a.state, p_a, opt_e.state, m, to_sac, into_ensemble)
            if into_ensemble:
                self.generators[k].set_state(agent.generator.get_state())
            else:
                agent.generator.set_state(self.generators[k].get_state())

    # ---- acting -------------------------------------------------------------------------

    def _noise(self, batch: int) -> Tensor:
        """(S, batch, A) standard-normal noise, member k's rows from member k's generator."""
        return torch.stack([torch.randn(batch, self.act_dim, generator=g) for g in self.generators])

    def _dist(self, obs: Tensor, eps: Tensor) -> tuple[Tensor, Tensor]:
        mean, log_std = self.actor(obs).chunk(2, dim=-1)
        return squashed_gaussian(mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX), eps)

    @torch.inference_mode()
    def act(self, obs: NDArray[Any], deterministic: bool = False) -> NDArray[np.float32]:
        """One action per member for its observation: ``obs`` (S, obs_dim) → (S, A)."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32)).unsqueeze(1)  # (S, 1, obs_dim)
        mean, log_std = self.actor(o).chunk(2, dim=-1)
        if deterministic:
            action = torch.tanh(mean)
        else:
            action = torch.tanh(mean + log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp() * self._noise(1))
        return action[:, 0].numpy().astype(np.float32, copy=False)

    # ---- learning -----------------------------------------------------------------------

    def learn(self, buffers: Sequence[ReplayBuffer], update_index: int) -> dict[str, Tensor]:
        """Sample each member's own buffer and take one :meth:`update` of every member."""
        return self.update([b.sample(self.config.batch_size) for b in buffers], update_index)

    def _check(self, name: str, losses: Tensor, update_index: int) -> None:
        """The NaN guard on the S losses of ``name``, naming the member (its values are unchanged)."""
        finite = torch.isfinite(losses)
        if not bool(finite.all()):
            k = int((~finite).nonzero()[0, 0])
            seed = self.seeds[k]
            who = f"member {k}" + ("" if seed is None else f" (seed {seed})")
            raise TrainingError(
                f"non-finite loss '{name}' = {losses[k].item()} of {who} at gradient update {update_index}; "
                "training stopped and the last good checkpoint is kept. Check the reward and observation "
                "for NaN/inf values, or lower the learning rate."
            )

    def _pairs(self, x: Tensor) -> Tensor:
        """(S, B, d) → (2S, B, d): each member's rows for both of its critics."""
        return x.repeat_interleave(2, dim=0)

    def _critics(self, net: EnsembleMLP, obs: Tensor, act: Tensor) -> Tensor:
        """Q_1, Q_2 of every member: (S, 2, B)."""
        q: Tensor = net(self._pairs(torch.cat([obs, act], dim=-1)))
        return q.view(self.n, 2, -1)

    def update(self, batches: Sequence[ReplayBatch], update_index: int) -> dict[str, Tensor]:
        """One gradient update of every member, member k on ``batches[k]``; returns SAC's
        metrics, each an (S,) tensor (member k's value at k)."""
        if len(batches) != self.n:
            raise InputError(f"an update of {self.n} members needs {self.n} batches, got {len(batches)}")
        obs, act, rew, nxt, term, disc = (torch.stack(t) for t in list(zip(*batches, strict=True))[:6])
        metrics: dict[str, Tensor] = {}
        if self.icm is not None:
            r_in, metrics = self._icm_step(obs, act, nxt, update_index)
            rew = rew + r_in  # r_t = r_in + r_ex enters the critic target
        alpha = self.log_alpha.detach().exp().unsqueeze(1)  # (S, 1)
        q, loss_q = self._critic_step(obs, act, rew, nxt, term, disc, alpha, update_index)
        loss_pi, log_prob, alpha_metrics = self._actor_step(obs, alpha, update_index)
        with torch.no_grad():  # polyak_update, member by member (Stacked)
            for t_param, o_param in zip(self._members("critic_target"), self._members("critic"), strict=True):
                t_param.lerp_(o_param, self.config.tau)
        metrics |= alpha_metrics
        metrics |= {
            "losses/qf": loss_q.detach(),
            "losses/actor": loss_pi.detach(),
            "charts/alpha": alpha.squeeze(1),
            "charts/q_mean": q.detach().mean(dim=(1, 2)),
            "charts/entropy": -log_prob.detach().mean(dim=1),
        }
        return metrics

    def _icm_step(
        self, obs: Tensor, act: Tensor, nxt: Tensor, update_index: int
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """``SAC._icm_step`` per member: r_in before the step (eq. 22), one step on eq. (23)."""
        c, icm, opt = self.config, self.icm, self.icm_opt
        assert isinstance(c, IRSACConfig) and icm is not None and opt is not None
        B = obs.shape[1]
        k = min(c.icm_batch_size or B, B)
        if k == B:
            forward_error, inverse_error = icm.terms(obs, act, nxt)
            r_in = c.icm_lambda * forward_error.detach()
        else:  # r_in for every row; the losses on the first k rows (ICM.split_terms)
            forward_error, inverse_error = icm.terms(obs[:, :k], act[:, :k], nxt[:, :k])
            with torch.no_grad():
                rest = icm.forward_error(obs[:, k:], act[:, k:], nxt[:, k:])
            r_in = c.icm_lambda * torch.cat([forward_error.detach(), rest], dim=1)
        l_fm, l_im = forward_error.mean(dim=1), inverse_error.mean(dim=1)
        loss_icm = c.icm_sigma * l_fm + (1.0 - c.icm_sigma) * l_im  # (S,), eq. (23)
        self._check("losses/icm", loss_icm, update_index)
        loss_icm.sum().backward()  # type: ignore[no-untyped-call]
        self._step(opt, "icm")
        return r_in, {
            "losses/icm": loss_icm.detach(),
            "losses/icm_forward": l_fm.detach(),
            "losses/icm_inverse": l_im.detach(),
            "charts/intrinsic_reward": r_in.mean(dim=1),
        }

    def _critic_step(
        self,
        obs: Tensor,
        act: Tensor,
        rew: Tensor,
        nxt: Tensor,
        term: Tensor,
        disc: Tensor,
        alpha: Tensor,
        update_index: int,
    ) -> tuple[Tensor, Tensor]:
        """``SAC._critic_step`` per member: the soft target (eq. 6), one step on eq. (5)."""
        with torch.no_grad():
            next_action, next_log_prob = self._dist(nxt, self._noise(obs.shape[1]))
            q_next = self._critics(self.critic_target, nxt, next_action).transpose(0, 1)  # (2, S, B)
            target = sac_critic_target(rew, term, disc, q_next, next_log_prob, alpha)
        q = self._critics(self.critic, obs, act)
        loss_q = 0.5 * (q - target.unsqueeze(1)).pow(2).mean(dim=2).sum(dim=1)  # (S,), eq. (5)
        self._check("losses/qf", loss_q, update_index)
        loss_q.sum().backward()  # type: ignore[no-untyped-call]
        self._step(self.critic_opt, "critic")
        return q, loss_q

    def _actor_step(
        self, obs: Tensor, alpha: Tensor, update_index: int
    ) -> tuple[Tensor, Tensor, dict[str, Tensor]]:
        """``SAC._actor_step`` per member: eq. (7) through the updated critics, and the
        temperature's loss in the same optimizer step."""
        action, log_prob = self._dist(obs, self._noise(obs.shape[1]))
        with frozen(self.critic):
            min_q_pi = self._critics(self.critic, obs, action).min(dim=1).values
        loss_pi = (alpha * log_prob - min_q_pi).mean(dim=1)  # (S,), eq. (7)
        self._check("losses/actor", loss_pi, update_index)
        loss, metrics = loss_pi, {}
        if self.config.autotune_alpha:
            loss_alpha = -(self.log_alpha.unsqueeze(1) * (log_prob.detach() + self.target_entropy)).mean(
                dim=1
            )
            self._check("losses/alpha", loss_alpha, update_index)
            loss = loss + loss_alpha
            metrics["losses/alpha"] = loss_alpha.detach()
        loss.sum().backward()  # type: ignore[no-untyped-call]
        self._step(self.actor_opt, "actor", "log_alpha")
        return loss_pi, log_prob, metrics
