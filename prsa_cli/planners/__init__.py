"""Classical navigation baselines: a mapless APF and a MoveBase-style stack.

* :mod:`~prsa_cli.planners.config` -- validated parameters (pydantic only, import-light);
* :mod:`~prsa_cli.planners.apf` -- artificial potential field on the LiDAR scan;
* :mod:`~prsa_cli.planners.costmap` -- ``costmap_2d``-style inflated costmaps, LiDAR obstacle layer;
* :mod:`~prsa_cli.planners.global_planner` -- Dijkstra / A* on a costmap;
* :mod:`~prsa_cli.planners.dwa` -- ``dwa_local_planner``-style DWA;
* :mod:`~prsa_cli.planners.movebase` -- the stack with ``move_base``'s recovery behaviours;
* :mod:`~prsa_cli.planners.planner_policy` -- both as a ``NavigationPolicy`` (``reset(env)``,
  ``act(obs, env)``, :mod:`prsa_cli.env.policy`).

Importing this package stays light: numba kernels load only when a planner is built.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from prsa_cli.planners.config import APFConfig, MoveBaseConfig, PlannerConfig, parse_planner_config

if TYPE_CHECKING:
    from prsa_cli.planners.planner_policy import APFPolicy, MoveBasePolicy

__all__ = ["APFConfig", "MoveBaseConfig", "PlannerConfig", "make_planner", "parse_planner_config"]


def make_planner(config: PlannerConfig) -> APFPolicy | MoveBasePolicy:
    """The navigation policy for a planner config (``kind = "apf"`` or ``"movebase"``)."""
    from prsa_cli.planners.planner_policy import APFPolicy, MoveBasePolicy

    if isinstance(config, APFConfig):
        return APFPolicy(config)
    if isinstance(config, MoveBaseConfig):
        return MoveBasePolicy(config)
    raise TypeError(f"not a planner config: {type(config).__name__}")
