"""The lever "train the 3 seeds of one configuration in one process, as one network ensemble
over a seed dimension": is one seed-ensembled SAC update cheaper than S updates?

    python benchmarks/seed_ensemble.py [--seeds 3] [--rounds 6] [--updates 200] [--threads 1]

A prototype of the update, not a trainer: S seeds' actors run as one ensemble (each layer
one ``baddbmm`` over (S, B, ·)), their 2·S critics and target critics as another, one fused
Adam per network kind over the stacked weights (Adam is elementwise, so each seed's slice
moves as its own Adam would), each seed's losses summed (disjoint parameters, so each seed
gets its own gradient). It starts from S real ``SAC`` agents of the default config (batch
128, 128×2) and checks, before timing, that 30 ensembled updates move every seed's
networks as 30 of that seed's own ``SAC.update`` calls on the same batches and noise do
(it prints the largest weight difference). Both sides run the NaN guard and return SAC's
metrics. Then it times, in alternating rounds (CPU and wall time), S separate
``SAC.update`` calls against one ensembled update on the same batches.

It measures the update only. A trainer built this way would also step S envs and act for S
observations in one forward pass, and would no longer give each seed the bit-exact result
of its own run: the two agree to float32 rounding, and rounding differences grow over a run.
"""

from __future__ import annotations

import argparse
import time
from itertools import pairwise

import numpy as np
import torch
from torch import Tensor, nn

from prsa_cli.agents.base import check_finite, polyak_update
from prsa_cli.agents.config import SACConfig
from prsa_cli.agents.networks import LOG_STD_MAX, LOG_STD_MIN, EnsembleLinear, frozen, squashed_gaussian
from prsa_cli.agents.optim import adam
from prsa_cli.agents.sac import SAC, sac_actor_loss, sac_alpha_loss, sac_critic_target

OBS_DIM, ACT_DIM = 44, 2


def stacked_mlp(n: int, widths: list[int]) -> nn.ModuleList:
    return nn.ModuleList(EnsembleLinear(n, a, b) for a, b in pairwise(widths))


def run_mlp(layers: nn.ModuleList, x: Tensor) -> Tensor:
    for i, layer in enumerate(layers):
        x = layer(x)
        if i < len(layers) - 1:
            x = torch.relu(x)
    return x


class SeedEnsembleSAC:
    """S seeds of SAC as one set of stacked networks (actor: S members, critics: 2·S)."""

    def __init__(self, agents: list[SAC]) -> None:
        c = agents[0].config
        self.c, self.S = c, len(agents)
        S = self.S
        self.actor = stacked_mlp(S, [OBS_DIM, *c.actor_hidden, 2 * ACT_DIM])
        self.critic = stacked_mlp(2 * S, [OBS_DIM + ACT_DIM, *c.critic_hidden, 1])
        self.critic_target = stacked_mlp(2 * S, [OBS_DIM + ACT_DIM, *c.critic_hidden, 1])
        with torch.no_grad():  # start from the agents' own weights
            for s, agent in enumerate(agents):
                linears = [m for m in agent.actor.net if isinstance(m, nn.Linear)]
                for layer, lin in zip(self.actor, linears, strict=True):
                    assert isinstance(layer, EnsembleLinear)
                    layer.weight[s].copy_(lin.weight.T)
                    layer.bias[s, 0].copy_(lin.bias)
                for mine, theirs in ((self.critic, agent.critic), (self.critic_target, agent.critic_target)):
                    for layer, src in zip(mine, theirs.layers, strict=True):
                        assert isinstance(layer, EnsembleLinear) and isinstance(src, EnsembleLinear)
                        layer.weight[2 * s : 2 * s + 2].copy_(src.weight)
                        layer.bias[2 * s : 2 * s + 2].copy_(src.bias)
        self.critic_target.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.stack([a.log_alpha.detach() for a in agents]))
        self.target_entropy = agents[0].target_entropy
        self.critic_opt = adam([(self.critic.parameters(), c.lr_critic)])
        self.actor_opt = adam([(self.actor.parameters(), c.lr_actor), ([self.log_alpha], c.lr_alpha)])

    def _actor(self, obs: Tensor, eps: Tensor) -> tuple[Tensor, Tensor]:
        mean, log_std = run_mlp(self.actor, obs).chunk(2, dim=-1)
        return squashed_gaussian(mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX), eps)

    def _pairs(self, x: Tensor) -> Tensor:
        """(S, B, d) → (2S, B, d): each seed's rows for both of its critics."""
        return x.repeat_interleave(2, dim=0)

    def update(self, batch: tuple[Tensor, ...], eps: Tensor) -> dict[str, Tensor]:
        """One update of every seed: ``batch`` is (obs, act, rew, next_obs, terminated), each
        (S, B, ·); ``eps`` (2, S, B, A) the noise of the target and of the actor step."""
        c, S = self.c, self.S
        obs, act, rew, nxt, term = batch
        alpha = self.log_alpha.detach().exp().unsqueeze(1)  # (S, 1)
        with torch.no_grad():
            next_action, next_log_prob = self._actor(nxt, eps[0])
            q_next = run_mlp(self.critic_target, self._pairs(torch.cat([nxt, next_action], -1)))
            q_next = q_next.view(S, 2, -1).transpose(0, 1)  # (2, S, B)
            target = sac_critic_target(rew, term, torch.full_like(rew, c.gamma), q_next, next_log_prob, alpha)
        q = run_mlp(self.critic, self._pairs(torch.cat([obs, act], -1))).view(S, 2, -1)
        loss_q = (0.5 * (q - target.unsqueeze(1)).pow(2).mean(dim=2).sum(dim=1)).sum()
        check_finite("losses/qf", loss_q, 0)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()  # type: ignore[no-untyped-call]
        self.critic_opt.step()

        action, log_prob = self._actor(obs, eps[1])
        with frozen(self.critic):
            q_pi = run_mlp(self.critic, self._pairs(torch.cat([obs, action], -1)))
        min_q = q_pi.view(S, 2, -1).min(1).values
        loss_pi = sum(sac_actor_loss(log_prob[s], min_q[s], alpha[s, 0]) for s in range(S))
        entropy = self.target_entropy
        loss_alpha = sum(sac_alpha_loss(self.log_alpha[s], log_prob[s], entropy) for s in range(S))
        assert isinstance(loss_pi, Tensor) and isinstance(loss_alpha, Tensor)
        check_finite("losses/actor", loss_pi, 0)
        check_finite("losses/alpha", loss_alpha, 0)
        self.actor_opt.zero_grad(set_to_none=True)
        (loss_pi + loss_alpha).backward()  # type: ignore[no-untyped-call]
        self.actor_opt.step()
        polyak_update(self.critic_target, self.critic, c.tau)
        # the metrics SAC.update returns (losses summed over the seeds, charts per seed): equal work
        return {
            "losses/qf": loss_q.detach(),
            "losses/actor": loss_pi.detach(),
            "losses/alpha": loss_alpha.detach(),
            "charts/alpha": alpha.squeeze(1),
            "charts/q_mean": q.detach().mean(dim=(1, 2)),
            "charts/entropy": -log_prob.detach().mean(dim=1),
        }


def random_batches(S: int, B: int, rng: np.random.Generator) -> list[tuple[Tensor, ...]]:
    def t(*shape: int) -> Tensor:
        return torch.from_numpy(rng.random(shape, dtype=np.float32))

    return [(t(B, OBS_DIM), t(B, ACT_DIM) * 2 - 1, t(B), t(B, OBS_DIM), torch.zeros(B)) for _ in range(S)]


def separate_update(agent: SAC, batch: tuple[Tensor, ...], eps: Tensor) -> None:
    """``SAC.update`` on ``batch`` with the given noise (its generator replaced for the call)."""
    from prsa_cli.agents.buffer import ReplayBatch

    obs, act, rew, nxt, term = batch
    B = obs.shape[0]
    noise = iter([eps[0], eps[1]])
    agent._noise = lambda batch: next(noise)  # type: ignore[method-assign]
    discounts = torch.full((B,), agent.config.gamma)
    agent.update(ReplayBatch(obs, act, rew, nxt, term, discounts, torch.ones(B), torch.zeros(B)), 0)


def check_equivalence(S: int, updates: int = 30) -> float:
    """Largest |Δ| between a seed's weights after ``updates`` ensembled updates and its own."""
    agents = [SAC(SACConfig(), OBS_DIM, ACT_DIM, seed) for seed in range(S)]
    ens = SeedEnsembleSAC(agents)
    B = agents[0].config.batch_size
    rng, noise = np.random.default_rng(0), torch.Generator().manual_seed(1)
    for _ in range(updates):
        batches = random_batches(S, B, rng)
        eps = torch.randn(2, S, B, ACT_DIM, generator=noise)
        for s, agent in enumerate(agents):
            separate_update(agent, batches[s], eps[:, s])
        ens.update(tuple(torch.stack([b[i] for b in batches]) for i in range(5)), eps)
    worst = 0.0
    with torch.no_grad():
        for s, agent in enumerate(agents):
            linears = [m for m in agent.actor.net if isinstance(m, nn.Linear)]
            for layer, lin in zip(ens.actor, linears, strict=True):
                assert isinstance(layer, EnsembleLinear)
                worst = max(worst, float((layer.weight[s] - lin.weight.T).abs().max()))
            for layer, src in zip(ens.critic, agent.critic.layers, strict=True):
                assert isinstance(layer, EnsembleLinear) and isinstance(src, EnsembleLinear)
                worst = max(worst, float((layer.weight[2 * s : 2 * s + 2] - src.weight).abs().max()))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    S = args.seeds
    print(f"max |Δweight| after 30 updates, ensemble against separate: {check_equivalence(S):.2e}")

    agents = [SAC(SACConfig(), OBS_DIM, ACT_DIM, seed) for seed in range(S)]
    ens = SeedEnsembleSAC(agents)
    B = agents[0].config.batch_size
    rng = np.random.default_rng(1)
    pool = [random_batches(S, B, rng) for _ in range(8)]
    stacked = [tuple(torch.stack([b[i] for b in batches]) for i in range(5)) for batches in pool]
    eps = torch.randn(2, S, B, ACT_DIM)

    def separate(n: int) -> None:
        for i in range(n):
            for s, agent in enumerate(agents):
                separate_update(agent, pool[i % 8][s], eps[:, s])

    def ensembled(n: int) -> None:
        for i in range(n):
            ens.update(stacked[i % 8], eps)

    separate(20)
    ensembled(20)
    # CPU time is the robust clock on a shared VM, but with 2 threads it also counts the
    # OpenMP workers' spinning, so wall time is reported beside it.
    clocks = {"cpu": time.process_time, "wall": time.perf_counter}
    times: dict[tuple[str, str], list[float]] = {(k, c): [] for k in ("separate", "ensemble") for c in clocks}
    for r in range(args.rounds):
        for name, fn in (("separate", separate), ("ensemble", ensembled))[:: 1 if r % 2 == 0 else -1]:
            start = {c: clock() for c, clock in clocks.items()}
            fn(args.updates)
            for c, clock in clocks.items():
                times[name, c].append((clock() - start[c]) / args.updates * 1e3)
    med = {k: float(np.median(v)) for k, v in times.items()}
    for (k, c), v in times.items():
        rounds = " / ".join(f"{x:.2f}" for x in v)
        print(f"{k} ({c}): {rounds} ms per update of all {S} seeds (median {med[k, c]:.2f})")
    for c in clocks:
        ratio = med["ensemble", c] / med["separate", c]
        print(f"ensemble / separate ({c}): {ratio:.3f}  (threads {args.threads}, batch {B})")


if __name__ == "__main__":
    main()
