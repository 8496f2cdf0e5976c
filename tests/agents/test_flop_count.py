"""The matmul work of one SAC update, counted by torch's FlopCounterMode, equals a hand count.

This pins the roofline of ``prsa bench train`` (its floor is peak / counted work) to an
independent derivation, and checks that the actor step really skips the critic's
weight-gradient matmuls (the critics are ``frozen`` there).
"""

from __future__ import annotations

from torch.utils.flop_counter import FlopCounterMode

from prsa_cli.agents.buffer import random_batch
from prsa_cli.agents.config import SACConfig, TD3Config
from prsa_cli.agents.sac import SAC
from prsa_cli.agents.td3 import TD3


def test_sac_update_flops_match_the_hand_count() -> None:
    B, o, a, h = 16, 6, 2, 32
    agent = SAC(SACConfig(actor_hidden=(h, h), critic_hidden=(h, h)), o, a, seed=0)
    counter = FlopCounterMode(display=False)
    with counter:
        agent.update(random_batch(B, o, a), 0)

    actor = o * h + h * h + h * 2 * a  # MACs per sample of one actor pass (μ and log σ head)
    critic = (o + a) * h + h * h + h  # MACs per sample of one critic member
    expected = (
        2
        * B
        * (
            actor  # target: ã' ~ π(s')
            + 2 * critic  # target: both target critics on (s', ã')
            + 2 * critic  # critic loss: forward, both members
            + 2 * critic  # ... backward: weight gradients of both members
            + 2 * (h * h + h)  # ... backward: input gradients of layers 2 and 3 (not of the input layer)
            + actor  # actor loss: ã ~ π(s)
            + 2 * critic  # ... min_k Q_k(s, ã), frozen weights, both members forward
            + 2 * critic  # ... backward into ã: input gradients of every layer, both members
            + actor  # ... actor backward: weight gradients
            + (h * h + h * 2 * a)  # ... actor backward: input gradients of layers 2 and 3
        )
    )
    assert counter.get_total_flops() == expected


def test_td3_actor_step_runs_q1_alone() -> None:
    """TD3's actor loss is -Q_1(s, μ(s)): the actor step computes critic member 1 only."""
    B, o, a, h = 16, 6, 2, 32
    agent = TD3(TD3Config(actor_hidden=(h, h), critic_hidden=(h, h)), o, a, seed=0)
    batch = random_batch(B, o, a)
    agent.update(batch, 0)  # policy_delay = 2: the second update has the actor step
    counter = FlopCounterMode(display=False)
    with counter:
        agent.update(batch, 1)

    actor = o * h + h * h + h * a  # MACs per sample of the deterministic actor
    critic = (o + a) * h + h * h + h  # MACs per sample of one critic member
    expected = (
        2
        * B
        * (
            actor  # target: μ̄(s')
            + 2 * critic  # target: both target critics
            + 2 * critic  # critic loss: forward, both members
            + 2 * critic  # ... backward: weight gradients of both members
            + 2 * (h * h + h)  # ... backward: input gradients of layers 2 and 3
            + actor  # actor loss: μ(s)
            + critic  # ... Q_1(s, μ(s)): one member forward, frozen weights
            + critic  # ... backward into μ(s): input gradients of every layer of that member
            + actor  # ... actor backward: weight gradients
            + (h * h + h * a)  # ... actor backward: input gradients of layers 2 and 3
        )
    )
    assert counter.get_total_flops() == expected
