"""A rejected lever, measured: SAC's two actor passes per update (s' for the critic target, s
for the actor step) as one pass over [s'; s].

    python benchmarks/one_actor_pass.py [--hidden 128] [--batch 128] [--rounds 12] [--updates 200]

The critic step between the two passes does not change the actor, so one pass over the
stacked batch with one (2B, A) noise draw computes the same actions and log-densities with
about half the small ops (the noise is the same numbers when B·A is a multiple of 16, as for
the default batch of 128). Its cost: the actor step's backward then runs over all 2B rows,
the s' rows with zero gradients: +11.6 % of the update's matmul work at 128 units.
This script checks that both variants train the same parameters to the bit over ``--check``
updates, then times them in alternating rounds in one process (one thread, denormals
flushed) and prints the medians and the median of the per-round ratios.
"""

from __future__ import annotations

import argparse
import copy

import torch
from torch import Tensor

from prsa_cli.agents.base import check_finite, polyak_update
from prsa_cli.agents.buffer import ReplayBatch, add_random_transitions
from prsa_cli.agents.config import SACConfig
from prsa_cli.agents.networks import frozen
from prsa_cli.agents.sac import SAC, sac_actor_loss, sac_alpha_loss, sac_critic_loss, sac_critic_target
from prsa_cli.bench.update_ab import compare_updates, report


class OneActorPassSAC(SAC):
    """SAC whose update takes one actor pass over [s'; s] (plain SAC configs only: no ICM)."""

    def update(self, batch: ReplayBatch, update_index: int) -> dict[str, Tensor]:
        c, B = self.config, batch.obs.shape[0]
        alpha = self.log_alpha.detach().exp()
        both_action, both_log_prob = self.actor(torch.cat([batch.next_obs, batch.obs]), self._noise(2 * B))
        next_action, next_log_prob = both_action[:B].detach(), both_log_prob[:B].detach()
        action, log_prob = both_action[B:], both_log_prob[B:]
        with torch.no_grad():
            q_next = self.critic_target(batch.next_obs, next_action)
            target = sac_critic_target(
                batch.rewards, batch.terminated, batch.discounts, q_next, next_log_prob, alpha
            )
        q = self.critic(batch.obs, batch.actions)
        loss_q = sac_critic_loss(q, target)
        check_finite("losses/qf", loss_q, update_index)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()  # type: ignore[no-untyped-call]
        self.critic_opt.step()
        with frozen(self.critic):
            min_q_pi = self.critic(batch.obs, action).min(dim=0).values
        loss_pi = sac_actor_loss(log_prob, min_q_pi, alpha)
        check_finite("losses/actor", loss_pi, update_index)
        loss_alpha = sac_alpha_loss(self.log_alpha, log_prob, self.target_entropy)
        check_finite("losses/alpha", loss_alpha, update_index)
        self.actor_opt.zero_grad(set_to_none=True)
        (loss_pi + loss_alpha).backward()  # type: ignore[no-untyped-call]
        self.actor_opt.step()
        polyak_update(self.critic_target, self.critic, c.tau)
        return {
            "losses/qf": loss_q.detach(),
            "losses/actor": loss_pi.detach(),
            "losses/alpha": loss_alpha.detach(),
            "charts/alpha": alpha,
            "charts/q_mean": q.detach().mean(),
            "charts/entropy": -log_prob.detach().mean(),
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--check", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    h = (args.hidden, args.hidden)
    config = SACConfig(actor_hidden=h, critic_hidden=h, batch_size=args.batch)
    assert config.autotune_alpha, "the variant above assumes the default automatic temperature"
    obs_dim, act_dim = 42, 2
    two_passes = SAC(config, obs_dim, act_dim, seed=0)
    one_pass = OneActorPassSAC(config, obs_dim, act_dim, seed=0)
    one_pass.load_state_dict(copy.deepcopy(two_passes.state_dict()))
    buffers = [add_random_transitions(agent.make_buffer(10_000, 0), 5000) for agent in (two_passes, one_pass)]
    result = compare_updates([two_passes, one_pass], buffers, args.check, args.rounds, args.updates)
    print(f"hidden {args.hidden}x2, batch {args.batch}: parameters after {args.check} updates "
          f"{'bit-identical' if result.same else 'differ'}")  # fmt: skip
    report(result, ("two passes", "one pass"))


if __name__ == "__main__":
    main()
