"""The peers of ``prsa bench learn``: Stable-Baselines3's and SBX's SAC, with their libraries'
defaults or with the hyperparameters of our ``MATCHED_TO`` agent (:func:`matched_kwargs`).
docs/agents/matched-peers.md lists what is matched and what a peer has no argument for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

from pydantic import BaseModel, Field

from prsa_cli.bench.learn_summary import Settings
from prsa_cli.errors import input_error

if TYPE_CHECKING:
    from prsa_cli.agents.config import SACConfig


class PeerLibrary(NamedTuple):
    package: str  # the import name; its top-level ``SAC`` is the algorithm
    critic_lr: str | None  # SAC's argument for the critics' own learning rate (None: one rate for all)


SB3 = PeerLibrary("stable_baselines3", None)
SBX = PeerLibrary("sbx", "qf_learning_rate")


class Peer(NamedTuple):
    library: PeerLibrary
    settings: Settings  # "defaults": the library's own; "matched": our MATCHED_TO agent's


PEERS: dict[str, Peer] = {
    "sb3_sac": Peer(SB3, "defaults"),
    "sbx_sac": Peer(SBX, "defaults"),
    "sb3_sac_matched": Peer(SB3, "matched"),
    "sbx_sac_matched": Peer(SBX, "matched"),
}
MATCHED_TO = "sac"  # the matched peers train with this agent's configuration: its env and hyperparameters


class PeerSettings(BaseModel):
    """What a peer was given: its SAC's constructor arguments beyond the env, the seed and the
    device, and (matched peers) each setting of ours it has no argument for."""

    arguments: dict[str, Any]
    unmatched: list[str] = Field(default_factory=list)


def matched_kwargs(algorithm: SACConfig, library: PeerLibrary) -> tuple[dict[str, Any], list[str]]:
    """The arguments that give ``library``'s SAC the hyperparameters of ``algorithm``, and a line
    for each of them it has no argument for (what the peer does instead).

    Both peers learn α with their actor's learning rate; SB3 has one rate for actor and critics.
    Activation (ReLU), two critics, Polyak update every gradient step, log σ clamped to [-20, 2]
    and a truncation not treated as terminal are both peers' defaults and ours.
    """
    if algorithm.ipaprec:
        raise input_error(
            None,
            "algorithm.ipaprec",
            f"the peers have no IPAPRec layer, so no peer can be matched to {MATCHED_TO}'s configuration",
            "set algorithm.ipaprec=false, or leave the *_matched peers out of --agents",
        )
    a = algorithm
    kwargs: dict[str, Any] = {
        "policy_kwargs": {"net_arch": {"pi": list(a.actor_hidden), "qf": list(a.critic_hidden)}},
        "learning_rate": a.lr_actor,
        "batch_size": a.batch_size,
        "buffer_size": a.buffer_size,
        "learning_starts": a.learning_starts,  # uniform random actions until then, as ours
        "gamma": a.gamma,
        "tau": a.tau,
        "train_freq": a.train_every,  # env steps between update phases
        "gradient_steps": a.gradient_steps,  # updates per phase
        # "auto_<α0>": α learnt from α0 (on log α, as ours); a number: α fixed
        "ent_coef": f"auto_{a.alpha_init}" if a.autotune_alpha else a.alpha_init,
        "target_entropy": "auto" if a.target_entropy is None else a.target_entropy,  # "auto": -|A|, as ours
    }
    unmatched: list[str] = []
    if library.critic_lr is not None:
        kwargs[library.critic_lr] = a.lr_critic
    elif a.lr_critic != a.lr_actor:
        unmatched.append(f"lr_critic {a.lr_critic:g}: the critics learn at learning_rate ({a.lr_actor:g})")
    if a.autotune_alpha and a.lr_alpha != a.lr_actor:
        unmatched.append(f"lr_alpha {a.lr_alpha:g}: α learns at learning_rate ({a.lr_actor:g})")
    return kwargs, unmatched
