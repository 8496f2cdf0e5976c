"""Enforced safety: a shield that replaces risky commands (:mod:`.shield`), and a policy
wrapper that puts it between any navigation policy and the env (:class:`ShieldedPolicy`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.env.kinematics import action_to_velocity, velocity_to_action
from prsa_cli.safety.obstacle_tracking import TrackerConfig
from prsa_cli.safety.shield import Decision, SafetyShield, ShieldConfig

if TYPE_CHECKING:
    from prsa_cli.env.policy import NavigationPolicy

__all__ = [
    "Decision",
    "SafetyShield",
    "ShieldConfig",
    "ShieldedPolicy",
    "TrackerConfig",
    "shield_episode_stats",
    "shield_for",
    "summarize_shield_stats",
]


def shield_for(
    env: Any, config: ShieldConfig | None = None, tracker: TrackerConfig | None = None
) -> SafetyShield:
    """The shield of a :class:`~prsa_cli.env.nav_env.MaplessNavEnv`'s robot and LiDAR."""
    robot, lidar = env.robot, env.lidar
    return SafetyShield(
        n_beams=lidar.n_beams, fov_deg=lidar.fov_deg, v_min=robot.v_min, v_max=robot.v_max,
        w_max=robot.w_max, dt=env.dt, decel=robot.accel_lin, config=config, tracker=tracker,
    )  # fmt: skip


class ShieldedPolicy:
    """``policy`` with every action passed through the shield; counts interventions per episode.

    Actions are the env's normalised a ∈ [-1, 1]²: mapped to (v, ω) with eq. (13), filtered
    on the current scan, and mapped back.
    """

    def __init__(self, policy: NavigationPolicy, shield: SafetyShield) -> None:
        self.policy, self.shield = policy, shield
        self.steps = 0
        self.interventions = 0
        self.change_total = 0.0

    def reset(self, env: Any = None) -> None:
        self.steps = self.interventions = 0
        self.change_total = 0.0
        self.shield.reset()
        self.policy.reset(env)

    def act(self, obs: Any, env: Any) -> np.ndarray[Any, Any]:
        a = np.asarray(self.policy.act(obs, env), dtype=np.float64)
        robot = env.robot
        v, w = action_to_velocity(float(np.clip(a[0], -1, 1)), float(np.clip(a[1], -1, 1)),
                                  robot.v_min, robot.v_max, robot.w_max)  # fmt: skip
        sim = env.sim
        decision = self.shield.filter(sim.ranges, v, w, pose=tuple(sim.pose), time=sim.time)
        self.steps += 1
        if not decision.intervened:
            return a.astype(np.float32)
        self.interventions += 1
        self.change_total += decision.change
        return np.asarray(
            velocity_to_action(decision.v, decision.w, robot.v_min, robot.v_max, robot.w_max),
            dtype=np.float32,
        )

    @property
    def intervention_rate(self) -> float:
        return self.interventions / self.steps if self.steps else 0.0

    @property
    def mean_change(self) -> float:
        return self.change_total / self.interventions if self.interventions else 0.0


def shield_episode_stats(
    stats: list[dict[str, float]], agent: ShieldedPolicy, _episode: object = None
) -> None:
    """Append one finished episode's shield statistics (``agent`` is reset per episode)."""
    stats.append(
        {"steps": agent.steps, "interventions": agent.interventions, "change_total": agent.change_total}
    )


def summarize_shield_stats(stats: list[dict[str, float]]) -> dict[str, float]:
    """``shield_rate``: interventions per step; ``shield_change``: the mean change of action when
    the shield intervened."""
    steps = sum(s["steps"] for s in stats)
    hits = sum(s["interventions"] for s in stats)
    return {
        "shield_rate": hits / steps if steps else 0.0,
        "shield_change": sum(s["change_total"] for s in stats) / hits if hits else 0.0,
    }
