"""Reward strategies: R1 (adaptive safety optimisation, eqs. 14–19), R2, R3 and SAC-SP.

Each strategy is called once per step with a :class:`RewardInput` and returns the
total reward and its named components; the components go into ``info`` under
``reward_components`` and always carry the same keys for one strategy (terminal
steps set the dense terms to 0), so loggers and vector envs see a fixed schema.

Eq. (14) is exclusive: a terminal step earns only ``r_success`` or ``r_collision``.
The constants are fitted to this robot (D_coll = 0.35 m, v_max = 0.5 m/s,
dt = 0.1 s, so at most 0.05 m of progress per step); docs/env.md has the table with
the unit and the reason for each.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, NamedTuple

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

from prsa_cli.env.configs import parse_config
from prsa_cli.env.observations import ETA_PAPER, ScanGeometry, ScanSpec, bearing_weight

Outcome = Literal["running", "success", "collision", "lost"]


class RewardInput(NamedTuple):
    """What a reward sees of one transition (all distances [m], angles [rad])."""

    outcome: Outcome  # of this step; "lost" (T_max reached) earns the dense reward
    d_goal_prev: float  # d_{t-1}, eq. (15)
    d_goal: float  # d_t, eq. (11)
    phi_goal: float  # φ_g ∈ [-π, π], eq. (12)
    d_min: float  # distance to the nearest obstacle surface (d_min of eq. 16, d_o of eq. 19)
    phi_min: float  # bearing of that point in the robot frame, 0 = ahead


# ---------------------------------------------------------------------------- configs


class _RewardConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    r_success: float = Field(100.0, gt=0.0, description="[-] terminal reward on reaching the goal, eq. (14)")
    r_collision: float = Field(-100.0, lt=0.0, description="[-] terminal reward on a collision, eq. (14)")
    kappa1: float = Field(30.0, ge=0.0, description="[1/m] weight of the progress d_{t-1} − d_t, eq. (15)")


class _SafetyConfig(_RewardConfig):
    kappa2: float = Field(-1.0, le=0.0, description="[1/m] proximity penalty slope, eq. (16); <= 0")
    kappa3: float = Field(0.6, gt=0.0, description="[m] distance at which the penalty of eq. (16) is 0")
    kappa_o: float = Field(0.6, gt=0.0, description="[m] penalty threshold of eq. (16), in (0, kappa3]")
    kappa4: float = Field(0.5, gt=0.0, description="[-] heading frequency of h_orient, eq. (18)")
    kappa5: float = Field(1.0, description="[-] offset of h_orient, eq. (18)")
    eta: float = Field(ETA_PAPER, gt=0.0, lt=1.0, description="[-] η of h_risk (eq. 8), in (0, 1)")

    @model_validator(mode="after")
    def _check_kappa_o(self) -> _SafetyConfig:
        if self.kappa_o > self.kappa3:
            raise ValueError(f"kappa_o={self.kappa_o} must lie in (0, kappa3={self.kappa3}] (eq. 16)")
        return self


class R1Config(_SafetyConfig):
    """``r1``: adaptive safety optimisation reward, eqs. (14)–(19)."""

    kind: Literal["r1"] = "r1"
    d_risk: float = Field(0.6, gt=0.0, description="[m] D_risk of eq. (19): ρ = 1 at or below it")
    d_safe: float = Field(1.0, gt=0.0, description="[m] D_safe of eq. (19): ρ = 0 at or above it")

    @model_validator(mode="after")
    def _check_distances(self) -> R1Config:
        if not self.d_risk < self.d_safe:
            raise ValueError(f"d_risk={self.d_risk} must be < d_safe={self.d_safe} (eq. 19)")
        return self


class R2Config(_SafetyConfig):
    """``r2``: R1's terms with a fixed weight in place of ρ(s)."""

    kind: Literal["r2"] = "r2"
    weight: float = Field(0.5, ge=0.0, le=1.0, description="[-] fixed ρ in eq. (17), in [0, 1]")


class R3Config(_RewardConfig):
    """``r3``: distance reward (eq. 15) plus the terminal rewards."""

    kind: Literal["r3"] = "r3"


class SACSPConfig(_RewardConfig):
    """``sacsp``: the compound auxiliary reward of the SAC-SP baseline, as interpreted here.

    r = κ1·(d_{t-1} − d_t) + c_heading·cos φ_g − c_obstacle·max(0, 1 − d_min/d_obstacle) − c_step.
    """

    kind: Literal["sacsp"] = "sacsp"
    c_heading: float = Field(0.1, ge=0.0, description="[-] weight of the heading alignment cos φ_g")
    c_obstacle: float = Field(1.0, ge=0.0, description="[-] weight of the obstacle-proximity penalty")
    d_obstacle: float = Field(1.0, gt=0.0, description="[m] the proximity penalty starts below this distance")
    c_step: float = Field(0.1, ge=0.0, description="[-] constant penalty per step")


RewardConfig = Annotated[R1Config | R2Config | R3Config | SACSPConfig, Field(discriminator="kind")]
REWARD_CONFIGS: dict[str, type[BaseModel]] = {
    "r1": R1Config,
    "r2": R2Config,
    "r3": R3Config,
    "sacsp": SACSPConfig,
}
_ADAPTER: TypeAdapter[RewardConfig] = TypeAdapter(RewardConfig)


def parse_reward_config(
    value: str | Mapping[str, Any] | BaseModel, source: str | Path | None = None
) -> RewardConfig:
    """A name, a mapping with ``kind`` or a config model -> validated config (else ``InputError``)."""
    return parse_config(value, _ADAPTER, REWARD_CONFIGS, "reward", source)


# ------------------------------------------------------------------ pure reward terms


def risk_weight(d_o: float, d_risk: float, d_safe: float) -> float:
    """ρ(s) of eq. (19): 1 at d_o <= D_risk, 0 at d_o >= D_safe, linear in between."""
    if d_o <= d_risk:
        return 1.0
    if d_o >= d_safe:
        return 0.0
    return (d_o - d_safe) / (d_risk - d_safe)  # eq. (19)


def proximity_penalty(d_min: float, kappa2: float, kappa3: float, kappa_o: float) -> float:
    """r_penalty of eq. (16): κ2·(κ3 − d_min) when d_min <= κ_o, else 0."""
    return kappa2 * (kappa3 - d_min) if d_min <= kappa_o else 0.0


def orientation_term(phi_goal: float, kappa4: float, kappa5: float) -> float:
    """h_orient of eq. (18): cos(κ4·φ_g) − κ5."""
    return math.cos(kappa4 * phi_goal) - kappa5


def nearest_threat(d_o: float, phi_o: float, eta: float, fov: float) -> float:
    """h_risk: eq. (8) for the nearest obstacle, sin(β·θ_o)·η^{d_o}; 0 outside the field of view."""
    return bearing_weight(phi_o, fov) * math.pow(eta, d_o)


# -------------------------------------------------------------------------- strategies


class Reward(ABC):
    """A reward strategy: ``reward(x) -> (total, components)``.

    ``components`` has the keys ``terms`` (which sum to the total), then
    ``diagnostics`` (reported, not summed), then ``success`` and ``collision``. On a
    terminal step every key but the terminal one is 0.
    """

    kind: ClassVar[str]
    terms: ClassVar[tuple[str, ...]]
    diagnostics: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: RewardConfig, scan: ScanGeometry) -> None:
        self.config = config
        self.fov = math.radians(scan.fov_deg)  # [rad] for eq. (9)
        self.components: tuple[str, ...] = (*self.terms, *self.diagnostics, "success", "collision")

    def __call__(self, x: RewardInput) -> tuple[float, dict[str, float]]:
        """Total reward (a Python float) and its named components for one step, eq. (14)."""
        if x.outcome == "success":
            return self._terminal("success", self.config.r_success)
        if x.outcome == "collision":
            return self._terminal("collision", self.config.r_collision)
        parts = self._dense(x)
        parts["success"] = 0.0
        parts["collision"] = 0.0
        total = 0.0
        for name in self.terms:
            total += parts[name]
        return total, parts

    def _terminal(self, name: str, value: float) -> tuple[float, dict[str, float]]:
        parts = dict.fromkeys(self.components, 0.0)
        parts[name] = value
        return value, parts

    @abstractmethod
    def _dense(self, x: RewardInput) -> dict[str, float]:
        """``terms`` and ``diagnostics`` of a non-terminal step."""


class _SafetyReward(Reward):
    """R1 and R2: r_close + r_penalty + (1 − ρ)·h_orient − ρ·h_risk, eqs. (15)–(18)."""

    terms = ("close", "penalty", "adaptive")
    diagnostics = ("rho", "h_orient", "h_risk")

    def __init__(self, config: RewardConfig, scan: ScanGeometry) -> None:
        super().__init__(config, scan)
        assert isinstance(config, _SafetyConfig)
        self._cfg: _SafetyConfig = config

    @abstractmethod
    def rho(self, d_o: float) -> float:
        """The weight of risk against heading in eq. (17)."""

    def _dense(self, x: RewardInput) -> dict[str, float]:
        cfg = self._cfg
        rho = self.rho(x.d_min)
        h_orient = orientation_term(x.phi_goal, cfg.kappa4, cfg.kappa5)  # eq. (18)
        h_risk = nearest_threat(x.d_min, x.phi_min, cfg.eta, self.fov)  # eq. (8)
        return {
            "close": cfg.kappa1 * (x.d_goal_prev - x.d_goal),  # eq. (15)
            "penalty": proximity_penalty(x.d_min, cfg.kappa2, cfg.kappa3, cfg.kappa_o),  # eq. (16)
            "adaptive": (1.0 - rho) * h_orient - rho * h_risk,  # eq. (17)
            "rho": rho,
            "h_orient": h_orient,
            "h_risk": h_risk,
        }


class R1(_SafetyReward):
    """Adaptive safety optimisation reward: ρ(s) from eq. (19)."""

    kind = "r1"

    def __init__(self, config: RewardConfig, scan: ScanGeometry) -> None:
        super().__init__(config, scan)
        assert isinstance(config, R1Config)
        self._d_risk = config.d_risk
        self._d_safe = config.d_safe

    def rho(self, d_o: float) -> float:
        return risk_weight(d_o, self._d_risk, self._d_safe)  # eq. (19)


class R2(_SafetyReward):
    """Safety optimisation reward under a fixed weight ρ = ``weight``."""

    kind = "r2"

    def __init__(self, config: RewardConfig, scan: ScanGeometry) -> None:
        super().__init__(config, scan)
        assert isinstance(config, R2Config)
        self._weight = config.weight

    def rho(self, d_o: float) -> float:
        return self._weight


class R3(Reward):
    """Distance reward only: κ1·(d_{t-1} − d_t), eq. (15), plus the terminal rewards."""

    kind = "r3"
    terms = ("close",)

    def _dense(self, x: RewardInput) -> dict[str, float]:
        return {"close": self.config.kappa1 * (x.d_goal_prev - x.d_goal)}  # eq. (15)


class SACSP(Reward):
    """Compound auxiliary reward of SAC-SP (documented interpretation; the paper gives only the name).

    progress κ1·(d_{t-1} − d_t); heading c_heading·cos φ_g; proximity
    −c_obstacle·max(0, 1 − d_min/d_obstacle); step −c_step.
    """

    kind = "sacsp"
    terms = ("close", "heading", "obstacle", "step")

    def __init__(self, config: RewardConfig, scan: ScanGeometry) -> None:
        super().__init__(config, scan)
        assert isinstance(config, SACSPConfig)
        self._cfg: SACSPConfig = config

    def _dense(self, x: RewardInput) -> dict[str, float]:
        cfg = self._cfg
        return {
            "close": cfg.kappa1 * (x.d_goal_prev - x.d_goal),
            "heading": cfg.c_heading * math.cos(x.phi_goal),
            "obstacle": -cfg.c_obstacle * max(0.0, 1.0 - x.d_min / cfg.d_obstacle),
            "step": -cfg.c_step,
        }


_STRATEGIES: dict[str, type[Reward]] = {cls.kind: cls for cls in (R1, R2, R3, SACSP)}


def make_reward(config: str | Mapping[str, Any] | BaseModel, lidar: ScanGeometry | None = None) -> Reward:
    """Build the reward strategy for ``config`` (a name, a mapping or a config).

    ``lidar`` gives the field of view used by h_risk (eq. 9); default the paper's 190°.
    Raises ``InputError`` naming the field and the allowed range for bad input.
    """
    cfg = parse_reward_config(config)
    return _STRATEGIES[cfg.kind](cfg, lidar or ScanSpec())
