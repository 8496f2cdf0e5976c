"""Which agent class serves which agent config: the one place that maps ``kind`` to code, so the
trainer stays algorithm-agnostic."""

from __future__ import annotations

from prsa_cli.agents.base import Agent
from prsa_cli.agents.config import AnyAgentConfig, TD3Config


def build_agent(config: AnyAgentConfig, obs_dim: int, act_dim: int, seed: int) -> Agent:
    """The agent for a config (torch's global RNG initialises the networks)."""
    if isinstance(config, TD3Config):
        from prsa_cli.agents.td3 import TD3

        return TD3(config, obs_dim, act_dim, seed)
    from prsa_cli.agents.sac import SAC

    return SAC(config, obs_dim, act_dim, seed)
