"""Validated parameters of the classical planners (APF and the MoveBase-style stack).

Import-light on purpose (pydantic only), so the experiment spec can put
``algorithm = "apf"`` or ``algorithm = "movebase"`` in its discriminated union
without pulling in numba. Every number carries its unit; ranges reject the
nonsense (negative gains, ``sim_time <= 0``, a sample count < 1) before any
episode starts. :func:`parse_planner_config` turns a pydantic ``ValidationError``
into :class:`prsa_cli.errors.InputError` (exit code 2).

Each MoveBase default is the ROS 1 default of ``costmap_2d``, ``global_planner`` /
``navfn``, ``dwa_local_planner`` or ``move_base`` (or Nav2's), named beside it, except the
robot's own limits (v <= 0.5 m/s, |w| <= 0.8 rad/s, D_coll = 0.35 m) and the few whose comment
gives the reason and the measurement on ``train`` (docs/tuning/movebase-tuning.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from prsa_cli.errors import InputError, input_error

_FROZEN = ConfigDict(extra="forbid", frozen=True)


class APFConfig(BaseModel):
    """Mapless artificial potential field (Khatib 1986) on the LiDAR scan.

    The "force" is a desired velocity in the robot frame, so it is measured in [m/s].
    """

    model_config = _FROZEN

    kind: Literal["apf"] = "apf"
    k_att: float = Field(
        1.0, gt=0.0, description="attractive gain [1/s]: F_att = k_att * d_g (quadratic zone)"
    )
    d_att: float = Field(
        1.0,
        gt=0.0,
        description="[m] goal distance beyond which the attraction is conic (|F_att| = k_att * d_att)",
    )
    k_rep: float = Field(
        0.01, ge=0.0, description="repulsive gain [m^4/s]: F = k_rep (1/rho - 1/rho0) / rho^2 per obstacle"
    )
    rho0: float = Field(
        0.6, gt=0.0, description="[m] influence distance of an obstacle (clearance, not range)"
    )
    rho_min: float = Field(
        0.02, gt=0.0, description="[m] smallest clearance used in the Khatib term (no 1/0)"
    )
    cluster_gap: float = Field(
        0.3, gt=0.0, description="[m] range jump between neighbouring beams that separates two obstacles"
    )
    k_w: float = Field(2.0, gt=0.0, description="heading gain [1/s]: w = k_w * angle(F)")
    heading_slowdown: bool = Field(
        True, description="scale v by cos(angle(F)); v = 0 when F points backwards"
    )


class CostmapConfig(BaseModel):
    """``costmap_2d`` parameters shared by the global and the local costmap."""

    model_config = _FROZEN

    # costmap_2d: the map's resolution, 0.05 m in every map here
    resolution: float = Field(0.05, gt=0.0, le=0.5, description="[m/cell]")
    # costmap_2d default 0.01 m; differs: r + 0.01 < D_coll = 0.35 m would plan into collisions, and 0.06
    # (D_coll - r + 0.01) collides on 5 of 100 train tasks, 0.1 (one cell more) on none
    footprint_padding: float = Field(
        0.1,
        ge=0.0,
        description="[m] added to the robot radius: inscribed 0.4 m = D_coll + one cell (quantization)",
    )
    # costmap_2d default 0.55 m
    inflation_radius: float = Field(0.55, gt=0.0, description="[m] distance up to which costs are inflated")
    # costmap_2d default 10 1/m
    cost_scaling_factor: float = Field(
        10.0, gt=0.0, description="[1/m] cost = 252 exp(-factor (d - inscribed)) inside the inflation radius"
    )
    # costmap_2d default 2.5 m
    obstacle_range: float = Field(2.5, gt=0.0, description="[m] LiDAR returns up to this range are marked")
    # costmap_2d default 3.0 m
    raytrace_range: float = Field(
        3.0, gt=0.0, description="[m] free space is cleared along beams up to this range"
    )
    # no single ROS default (configs use 3-6 m; Nav2 5 m): 5 m reaches 98 of 100 train tasks, 4 m 99
    local_size: float = Field(4.0, gt=0.0, description="[m] side of the rolling-window local costmap")
    # not a ROS parameter: a free margin so that wall-less worlds have a map around the robot
    map_padding: float = Field(1.0, ge=0.0, description="[m] free margin added around the world bounds")


class GlobalPlannerConfig(BaseModel):
    """NavFn / ``global_planner``-like grid search."""

    model_config = _FROZEN

    # navfn / global_planner default: Dijkstra (use_dijkstra true)
    algorithm: Literal["dijkstra", "astar"] = "dijkstra"
    # global_planner default 50
    neutral_cost: float = Field(
        50.0, gt=0.0, description="cost of one free cell step [-] (global_planner default)"
    )
    # global_planner default 3.0
    cost_factor: float = Field(3.0, ge=0.0, description="weight of the costmap value in the step cost [-]")
    # global_planner default 253
    lethal_cost: int = Field(253, ge=1, le=255, description="cells with cost >= this are impassable [-]")
    # move_base default 0.0 Hz
    planner_frequency: float = Field(
        0.0, ge=0.0, description="[Hz] replanning rate; 0 plans once per goal and on failures"
    )
    # not in ROS (issue 33): the map_guide's fallback; off reproduces move_base
    static_fallback: bool = Field(
        True,
        description="when the marked costmap has no path, plan on the static map (as map_guide does); "
        "not in ROS, where a stale mark closes the passage until a recovery clears it",
    )


class DWAConfig(BaseModel):
    """``dwa_local_planner`` parameters (the names are the ROS ones)."""

    model_config = _FROZEN

    # dwa_local_planner default 0.55 m/s; the robot's limit is 0.5
    max_vel_x: float = Field(0.5, gt=0.0, description="[m/s]")
    # dwa_local_planner default 0.0 m/s
    min_vel_x: float = Field(0.0, ge=0.0, description="[m/s] (this robot cannot reverse)")
    # dwa_local_planner default 1.0 rad/s; the robot's limit is 0.8
    max_vel_theta: float = Field(0.8, gt=0.0, description="[rad/s]")
    # dwa_local_planner default 0.1 m/s
    min_trans_vel: float = Field(
        0.1, ge=0.0, description="[m/s] with |w| < min_rot_vel, slower samples are dropped"
    )
    # dwa_local_planner default 0.4 rad/s; differs: 0.4 > 3.2 x 0.1 rad/s, out of the window from w = 0;
    # with the other ROS defaults 0.4 reaches 94 of 100 train tasks, 0.2 all 100
    # (docs/tuning/movebase-tuning.md)
    min_rot_vel: float = Field(0.2, ge=0.0, description="[rad/s] see min_trans_vel")
    # dwa_local_planner default 2.5 m/s^2
    acc_lim_x: float = Field(
        2.5, gt=0.0, description="[m/s^2] sets the dynamic window with the control period"
    )
    # dwa_local_planner default 3.2 rad/s^2
    acc_lim_theta: float = Field(3.2, gt=0.0, description="[rad/s^2]")
    # dwa_local_planner default 3 (x 20); differs: 3 x 20 reaches 95 of 100 train tasks, 20 x 40 99
    vx_samples: int = Field(20, ge=1, description="[-] linear-velocity samples in the window")
    # dwa_local_planner default 20; differs: see vx_samples
    vth_samples: int = Field(40, ge=1, description="[-] angular-velocity samples in the window")
    # dwa_local_planner default 1.7 s
    sim_time: float = Field(1.7, gt=0.0, le=10.0, description="[s] forward-simulation horizon")
    # dwa_local_planner default 0.025 m
    sim_granularity: float = Field(0.025, gt=0.0, description="[m] step between trajectory points")
    # dwa_local_planner default 0.1 rad
    angular_sim_granularity: float = Field(0.1, gt=0.0, description="[rad] step between trajectory points")
    # dwa_local_planner default 32.0
    path_distance_bias: float = Field(
        32.0, ge=0.0, description="[1/m] weight of the distance to the global path"
    )
    # dwa_local_planner default 24.0
    goal_distance_bias: float = Field(
        24.0, ge=0.0, description="[1/m] weight of the distance to the local goal"
    )
    # dwa_local_planner default 0.01
    occdist_scale: float = Field(
        0.01, ge=0.0, description="[-] weight of the max costmap value on the trajectory"
    )
    # dwa_local_planner default 0.325 m
    forward_point_distance: float = Field(
        0.325, ge=0.0, description="[m] nose point for the alignment critics"
    )
    # dwa_local_planner default 0.05 m
    oscillation_reset_dist: float = Field(
        0.05, ge=0.0, description="[m] travel that resets oscillation flags"
    )
    # dwa_local_planner default 0.2 rad
    oscillation_reset_angle: float = Field(
        0.2, ge=0.0, description="[rad] rotation that resets oscillation flags"
    )
    # base_local_planner prunePlan: 1 m behind the robot
    prune_distance: float = Field(1.0, gt=0.0, description="[m] plan points passed farther behind are pruned")


RecoveryBehavior = Literal["conservative_reset", "rotate", "aggressive_reset", "clear_around"]


class RecoveryConfig(BaseModel):
    """``move_base`` recovery: the behaviours are tried in order; after the last one, it gives up."""

    model_config = _FROZEN

    # move_base's sequence, with its aggressive reset (which keeps the marks within 2 inscribed radii,
    # so it cannot reopen a passage closed next to the robot) replaced by Nav2's clear-around
    behaviors: tuple[RecoveryBehavior, ...] = ("conservative_reset", "rotate", "clear_around", "rotate")
    # move_base default 3.0 m
    conservative_reset_dist: float = Field(
        3.0, gt=0.0, description="[m] marks outside this square are forgotten"
    )
    # move_base: the aggressive reset's square is 4 x the circumscribed radius
    aggressive_reset_factor: float = Field(
        4.0, gt=0.0, description="[-] aggressive reset square = factor * inscribed radius (ROS: 4)"
    )
    # Nav2 ClearCostmapAroundRobot default reset_distance 1.0 m
    clear_around_dist: float = Field(
        1.0, gt=0.0, description="[m] clear_around forgets the marks inside this square (Nav2 default)"
    )
    # move_base default 5.0 s
    planner_patience: float = Field(
        5.0, ge=0.0, description="[s] planning may fail this long before recovery"
    )
    # move_base default 15.0 s
    controller_patience: float = Field(15.0, ge=0.0, description="[s] DWA may fail this long before recovery")
    # move_base default 0.0 s (off)
    oscillation_timeout: float = Field(
        0.0, ge=0.0, description="[s] no progress this long triggers recovery; 0 off"
    )
    # move_base default 0.5 m
    oscillation_distance: float = Field(0.5, gt=0.0, description="[m] travel that counts as progress")
    # rotate_recovery default max_rotational_vel 1.0 rad/s; the robot's limit is 0.8
    rotate_speed: float = Field(
        0.8, gt=0.0, description="[rad/s] in-place rotation speed of the rotate recovery"
    )


class MoveBaseConfig(BaseModel):
    """The MoveBase-style stack: global planner on the inflated map, DWA, recoveries."""

    model_config = _FROZEN

    kind: Literal["movebase"] = "movebase"
    costmap: CostmapConfig = CostmapConfig()
    global_planner: GlobalPlannerConfig = GlobalPlannerConfig()
    dwa: DWAConfig = DWAConfig()
    recovery: RecoveryConfig = RecoveryConfig()

    @model_validator(mode="after")
    def _consistent(self) -> MoveBaseConfig:
        if self.dwa.min_vel_x > self.dwa.max_vel_x:
            raise ValueError("dwa.min_vel_x must not exceed dwa.max_vel_x")
        if self.costmap.raytrace_range < self.costmap.obstacle_range:
            raise ValueError(
                "costmap.raytrace_range must be >= costmap.obstacle_range (stale marks would stay)"
            )
        if self.costmap.inflation_radius < self.costmap.resolution:
            raise ValueError("costmap.inflation_radius must be at least one cell (costmap.resolution)")
        return self


PlannerConfig = APFConfig | MoveBaseConfig


def parse_planner_config(data: dict[str, Any], source: str | Path | None = None) -> PlannerConfig:
    """Validate a planner table (``{"kind": "apf", ...}``); bad input raises :class:`InputError` (exit 2)."""
    kind = data.get("kind")
    model: type[APFConfig] | type[MoveBaseConfig]
    if kind == "apf":
        model = APFConfig
    elif kind == "movebase":
        model = MoveBaseConfig
    else:
        raise input_error(
            source, "kind", f"unknown planner {kind!r}", "use kind = 'apf' or kind = 'movebase'"
        )
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise _validation_to_input_error(exc, source) from None


def _validation_to_input_error(exc: ValidationError, source: str | Path | None) -> InputError:
    first = exc.errors()[0]
    field = ".".join(str(part) for part in first["loc"]) or None
    given = (
        f" (given: {first['input']!r})" if "input" in first and not isinstance(first["input"], dict) else ""
    )
    more = f"; and {len(exc.errors()) - 1} more problem(s)" if len(exc.errors()) > 1 else ""
    return input_error(
        source, field, f"{first['msg']}{given}{more}", "see docs/planners.md for the allowed ranges"
    )
