"""The strategy configs an experiment spec composes, gathered from their own packages.

Observations and rewards come from :mod:`prsa_cli.env`, learning agents from
:mod:`prsa_cli.agents.config` and classical planners from
:mod:`prsa_cli.planners.config`. Each is a pydantic model with a ``kind``
discriminator, so the spec embeds them as discriminated unions. All of these
modules are import-light (pydantic only).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field

from prsa_cli.agents.config import IRSACConfig, SACConfig, TD3Config
from prsa_cli.env.observations import ObservationConfig, PRSAConfig
from prsa_cli.env.rewards import R1Config, RewardConfig
from prsa_cli.planners.config import APFConfig, MoveBaseConfig

AlgorithmConfig = Annotated[
    SACConfig | IRSACConfig | TD3Config | APFConfig | MoveBaseConfig, Field(discriminator="kind")
]
AnyAlgorithm = SACConfig | IRSACConfig | TD3Config | APFConfig | MoveBaseConfig
LearnerConfig = SACConfig | IRSACConfig | TD3Config  # trained by prsa train
PlannerConfig = APFConfig | MoveBaseConfig  # evaluation-only: nothing to train
LEARNED_KINDS = ("sac", "irsac", "td3")
PLANNER_KINDS = ("apf", "movebase")


def is_planner(algorithm: Any) -> bool:
    return isinstance(algorithm, APFConfig | MoveBaseConfig)


# the paper's method, the default of every configuration
DEFAULT_OBSERVATION = PRSAConfig()
DEFAULT_REWARD = R1Config()
DEFAULT_ALGORITHM = IRSACConfig()

__all__ = [
    "DEFAULT_ALGORITHM",
    "DEFAULT_OBSERVATION",
    "DEFAULT_REWARD",
    "LEARNED_KINDS",
    "PLANNER_KINDS",
    "AlgorithmConfig",
    "AnyAlgorithm",
    "LearnerConfig",
    "ObservationConfig",
    "PlannerConfig",
    "RewardConfig",
    "is_planner",
]


# --------------------------------------------------------------------------- worlds
def builtin_worlds() -> list[str]:
    """Names of the built-in worlds (from the simulator's catalog)."""
    from prsa_cli.simulator.catalog import builtin_world_names

    return list(builtin_world_names())


def check_world(name_or_path: str) -> None:
    """Load a world (builtin name, world TOML or ROS map YAML); raises InputError if malformed."""
    from prsa_cli.simulator.catalog import load_world

    load_world(name_or_path)
