"""A policy as it is deployed: a planner or a logged agent, on the map's plan and/or shielded.

``make_policy`` builds the deterministic evaluation policy of a configuration;
``deployed`` wraps it in the map guide (``--guide map``: sub-goals on the global plan of
the static map) and/or the safety shield (``--shield on``). Every layer implements
:class:`~prsa_cli.env.policy.NavigationPolicy`, so the episode loop never knows which.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from prsa_cli.evaluation.episodes import Episode
from prsa_cli.experiments.spec import ConfigurationSpec

if TYPE_CHECKING:
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.env.policy import NavigationPolicy

ShieldStats = list[dict[str, float]]  # one dict of shield statistics per episode


def make_policy(config: ConfigurationSpec, model: Path | None, env: MaplessNavEnv) -> NavigationPolicy:
    """The deterministic evaluation policy: a planner, or the agent of a logged model file."""
    if config.evaluation_only:
        from prsa_cli.planners import make_planner

        return make_planner(config.planner)
    import torch

    from prsa_cli.agents.trainer import load_policy

    torch.set_num_threads(config.threads)
    if model is None:
        raise ValueError(f"configuration {config.name} is learned: its evaluation needs a model file")
    return load_policy(model, env)


def deployed(
    policy: NavigationPolicy, env: MaplessNavEnv, shield: bool, guide: bool
) -> tuple[NavigationPolicy, ShieldStats | None]:
    """``policy`` as deployed: driving to sub-goals on the map's plan (``guide``), and/or through
    the safety shield (``shield``; then also the list its per-episode statistics go into)."""
    driver: NavigationPolicy = policy
    if guide:
        from prsa_cli.planners.map_guide import GuidedPolicy

        driver = GuidedPolicy(driver)
    if not shield:
        return driver, None
    from prsa_cli.safety import ShieldedPolicy, shield_for

    return ShieldedPolicy(driver, shield_for(env)), []


def after_episode(
    episode: Episode, *, driver: NavigationPolicy, stats: ShieldStats | None, advance: Callable[[int], None]
) -> None:
    """Book-keeping after each episode: the shield's statistics (if shielded), then progress."""
    if stats is not None:
        from prsa_cli.safety import ShieldedPolicy, shield_episode_stats

        assert isinstance(driver, ShieldedPolicy), "shield statistics come from a shielded policy"
        shield_episode_stats(stats, driver, episode)
    advance(1)
