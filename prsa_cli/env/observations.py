"""Observation strategies: Raw, LN, Rec, IPAPRec and PRSA (paper sections 3.2 and 4.1).

Each strategy is a small class with ``space()`` and ``observe(...)`` (the HighwayEnv
pattern), built from a pydantic config chosen by its ``kind``. Every observation is
``[scan features (m), goal (2), obstacle (2, PRSA only by default), velocity (2)]``,
float32; ``layout`` gives the slice of each block. The normalisations are listed in
one table in ``docs/env.md``.

Pooling (eqs. 2 and 10) works for any beam count n. With the window k the scan is
cut into m = ⌈n / k⌉ sectors; alternatively ``sectors`` fixes m directly (to run a
policy trained with 190 beams on a 730-beam LiDAR, keep ``sectors=38``). Sector s
covers beams [b_s, b_{s+1}) with b_s = ⌊s·n/m + ½⌋: m sectors of equal angle fov/m as
closely as the beam grid allows, sizes differing by at most one beam. When k (or m)
divides n this is exactly the paper's fixed window. ``strict_pooling=True`` refuses
uneven windows instead.

The hot path: pooling boundaries, weights and normalisation constants are computed at
construction, and one compiled call (:mod:`prsa_cli.env._kernels`) fills an
observation; the numpy methods here are the reference and the fallback without numba.
One ``observe`` allocates only the returned array. The configs live in
:mod:`prsa_cli.env.observation_configs` (re-exported here), which imports only pydantic,
so experiment specs can compose them cheaply.
"""

from __future__ import annotations

import functools
import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from prsa_cli.env.observation_configs import (
    ETA_PAPER,
    OBSERVATION_CONFIGS,
    IPAPRecConfig,
    LNConfig,
    ObservationConfig,
    PooledConfig,
    PRSAConfig,
    RawConfig,
    RecConfig,
    parse_observation_config,
)
from prsa_cli.env.observation_modes import MAX_THREAT, MIN_RECIPROCAL, MIN_SCALED
from prsa_cli.errors import input_error

if TYPE_CHECKING:
    from gymnasium import spaces

__all__ = [  # with the configs, re-exported from observation_configs
    "ETA_PAPER",
    "LN",
    "OBSERVATION_CONFIGS",
    "PRSA",
    "IPAPRec",
    "IPAPRecConfig",
    "LNConfig",
    "Observation",
    "ObservationConfig",
    "PRSAConfig",
    "PooledConfig",
    "Raw",
    "RawConfig",
    "Rec",
    "RecConfig",
    "RobotLimits",
    "ScanGeometry",
    "ScanSpec",
    "VelocityLimits",
    "beam_angles",
    "bearing_weight",
    "make_observation",
    "parse_observation_config",
    "pool_starts",
    "prsa_weights",
]

FloatArray = NDArray[np.float64]
ObsArray = NDArray[np.float32]

INV_PI = 1.0 / math.pi


class ScanGeometry(Protocol):
    """What a strategy needs to know of the LiDAR (``simulator.lidar.LidarConfig`` fits)."""

    @property
    def n_beams(self) -> int: ...
    @property
    def fov_deg(self) -> float: ...
    @property
    def range_min(self) -> float: ...
    @property
    def range_max(self) -> float: ...


class VelocityLimits(Protocol):
    """What a strategy needs to know of the robot (``simulator.robot.RobotConfig`` fits)."""

    @property
    def v_min(self) -> float: ...
    @property
    def v_max(self) -> float: ...
    @property
    def w_max(self) -> float: ...


@dataclass(frozen=True)
class ScanSpec:
    """A plain :class:`ScanGeometry` for use without the simulator (tests, figures)."""

    n_beams: int = 190
    fov_deg: float = 190.0  # [deg]
    range_min: float = 0.15  # [m]
    range_max: float = 8.0  # [m]


@dataclass(frozen=True)
class RobotLimits:
    """A plain :class:`VelocityLimits`: the paper's robot, section 4.2.1."""

    v_min: float = 0.0  # [m/s]
    v_max: float = 0.5  # [m/s]
    w_max: float = 0.8  # [rad/s]


def beam_angles(n_beams: int, fov: float) -> FloatArray:
    """Beam directions [rad] in the robot frame, index 0 = rightmost: -fov/2 + (i + ½)·fov/n."""
    return -fov / 2.0 + (np.arange(n_beams, dtype=np.float64) + 0.5) * (fov / n_beams)


def prsa_weights(n_beams: int, fov_deg: float) -> FloatArray:
    """α(θ_i) = sin(β·θ_i) with β = 180/φ_f and θ_i = (i + ½)·φ_f/n in degrees, eq. (9).

    θ_i runs across the field of view from 0 (rightmost) to φ_f, so β·θ_i spans
    0°..180° and the weight peaks straight ahead.
    """
    beta = 180.0 / fov_deg  # eq. (9)
    theta_deg = (np.arange(n_beams, dtype=np.float64) + 0.5) * (fov_deg / n_beams)
    weights: FloatArray = np.sin(np.radians(beta * theta_deg))
    return weights


def bearing_weight(bearing: float, fov: float) -> float:
    """α of eq. (9) for one direction ``bearing`` [rad] in the robot frame (0 = ahead).

    θ = bearing + fov/2 is the angle measured from the right edge of the field of
    view. Directions outside the field of view (behind the robot) weigh 0.
    """
    theta = bearing + 0.5 * fov
    if theta <= 0.0 or theta >= fov:
        return 0.0
    return math.sin(math.pi * theta / fov)  # eq. (9) with β·θ in radians = π·θ/φ_f


def pool_starts(n_beams: int, sectors: int) -> NDArray[np.intp]:
    """Start index of each of ``sectors`` equal-angle windows over ``n_beams`` beams.

    b_s = ⌊s·n/m + ½⌋ in integer arithmetic; window s is [b_s, b_{s+1}).
    """
    s = np.arange(sectors, dtype=np.int64)
    return ((2 * s * n_beams + sectors) // (2 * sectors)).astype(np.intp)


# -------------------------------------------------------------------------- strategies


Backend = Literal["numba", "numpy"]


@functools.cache
def _load_kernels() -> Any | None:
    try:
        from prsa_cli.env import _kernels
    except ImportError as exc:  # numba missing or broken: the numpy path computes the same
        warnings.warn(f"numba kernels unavailable ({exc}); using numpy", RuntimeWarning, stacklevel=3)
        return None
    return _kernels


class Observation(ABC):
    """An observation strategy: fixed ``size``, a float32 ``space()`` and ``observe(...)``.

    Attributes:
        config: the validated config.
        scan_size: m, the number of scan features at the start of the vector.
        size: total length of the observation.
        layout: block name -> slice (``scan``, ``goal``, ``obstacle`` if present, ``velocity``).
        backend: ``"numba"`` (compiled pooling) or ``"numpy"`` (the reference).
    """

    kind: ClassVar[str]

    def __init__(
        self, config: ObservationConfig, scan: ScanGeometry, robot: VelocityLimits, backend: Backend = "numba"
    ) -> None:
        self.config = config
        self.n_beams = int(scan.n_beams)
        self.fov = math.radians(scan.fov_deg)  # [rad]
        self.range_min = float(scan.range_min)  # [m]
        self.range_max = float(scan.range_max)  # [m]
        self.scan_size = self._scan_size()
        m = self.scan_size
        blocks = [("scan", m), ("goal", 2)]
        if config.obstacle_state:
            blocks.append(("obstacle", 2))
        blocks.append(("velocity", 2))
        self.layout: dict[str, slice] = {}
        start = 0
        for name, width in blocks:
            self.layout[name] = slice(start, start + width)
            start += width
        self.size = start

        self._inv_range_max = 1.0 / self.range_max
        self._inv_goal_max = 1.0 / config.goal_distance_max
        self._inv_v_max = 1.0 / robot.v_max
        self._inv_w_max = 1.0 / robot.w_max
        self._v_low = robot.v_min / robot.v_max
        self._beam_angles = beam_angles(self.n_beams, self.fov)
        self._obstacle = config.obstacle_state

        low = np.empty(self.size, np.float32)
        high = np.empty(self.size, np.float32)
        low[:m], high[:m] = self._scan_bounds()
        g = self.layout["goal"].start
        low[g : g + 2] = (0.0, -1.0)
        high[g : g + 2] = (1.0, 1.0)
        if self._obstacle:
            o = self.layout["obstacle"].start
            low[o : o + 2] = (0.0, -1.0)
            high[o : o + 2] = (1.0, 1.0)
        low[-2:] = (self._v_low, -1.0)
        high[-2:] = (1.0, 1.0)
        self._low, self._high = low, high

        self._kernels = _load_kernels() if backend == "numba" else None
        self.backend: Backend = "numba" if self._kernels is not None else "numpy"
        # what the compiled path needs besides the scan, in the P_* order
        self._params = np.array(
            [self._inv_goal_max, self._inv_range_max, self._inv_v_max, self._v_low, self._inv_w_max]
        )
        self._weights = np.ones(self.n_beams)
        self._mode, self._a = self._kernel_mode()

    @property
    def beam_weights(self) -> FloatArray:
        """The per-beam weights applied before pooling (PRSA's bearing weights β; ones otherwise)."""
        return np.asarray(self._weights, dtype=np.float64).copy()

    def space(self) -> spaces.Box:
        """The observation space: a float32 Box with per-element bounds."""
        from gymnasium import spaces  # here, so that the configs stay import-light for specs

        return spaces.Box(self._low.copy(), self._high.copy(), dtype=np.float32)

    def observe(self, ranges: FloatArray, d_goal: float, phi_goal: float, v: float, w: float) -> ObsArray:
        """One observation from a scan and the robot's goal and velocity state.

        Args:
            ranges: (n_beams,) float64 ranges [m] clipped to [L_min, L_max], index 0 = rightmost.
            d_goal: distance to the goal [m], eq. (11).
            phi_goal: bearing of the goal [rad] in [-π, π], eq. (12).
            v: linear velocity [m/s]; w: angular velocity [rad/s].

        Returns:
            A new float32 array of length ``size`` that lies in ``space()``.
        """
        obs = np.empty(self.size, np.float32)
        if self._kernels is not None:
            self._kernels.observe_kernel(
                self._mode, ranges, self._weights, self._a, self._starts, self._beam_angles, self._params,
                self._obstacle, float(d_goal), float(phi_goal), float(v), float(w), obs,
            )  # fmt: skip
            return obs
        m = self.scan_size
        self._scan_features(ranges, obs[:m])
        if self._obstacle:
            i = int(ranges.argmin())  # the nearest return the robot can see
            obs[m + 2] = ranges[i] * self._inv_range_max
            obs[m + 3] = self._beam_angles[i] * INV_PI
        obs[m] = min(d_goal * self._inv_goal_max, 1.0)
        obs[m + 1] = phi_goal * INV_PI
        obs[-2] = min(max(v * self._inv_v_max, self._v_low), 1.0)
        obs[-1] = min(max(w * self._inv_w_max, -1.0), 1.0)
        return obs

    def _scan_size(self) -> int:
        self._starts: NDArray[np.intp] = np.arange(self.n_beams, dtype=np.intp)  # 1-beam windows
        return self.n_beams

    def _kernel_mode(self) -> tuple[int, float]:
        """(mode, a) of :func:`prsa_cli.env._kernels.observe_kernel` for this strategy."""
        return MIN_SCALED, self._inv_range_max  # over 1-beam windows (Raw) or pooled (LN): y / L_max

    @abstractmethod
    def _scan_bounds(self) -> tuple[float, float]:
        """(low, high) of the scan features."""

    @abstractmethod
    def _scan_features(self, ranges: FloatArray, out: ObsArray) -> None:
        """numpy reference: write the m scan features into ``out`` (a float32 view)."""


class Raw(Observation):
    """All n ranges divided by L_max."""

    kind = "raw"

    def _scan_bounds(self) -> tuple[float, float]:
        return 0.0, 1.0

    def _scan_features(self, ranges: FloatArray, out: ObsArray) -> None:
        np.multiply(ranges, self._inv_range_max, out=out)


class _Pooled(Observation):
    """Shared pooling set-up: the window boundaries are computed once, here."""

    def _scan_size(self) -> int:
        cfg = self.config
        assert isinstance(cfg, PooledConfig)
        n = self.n_beams
        if cfg.sectors is not None:
            m, field, what = cfg.sectors, "observation.sectors", f"sectors={cfg.sectors}"
        else:
            m, field, what = -(-n // cfg.k), "observation.k", f"k={cfg.k}"
        if m > n or (cfg.sectors is None and cfg.k > n):
            raise input_error(
                None,
                field,
                f"{what} needs more beams than the LiDAR has ({n})",
                f"use a value between 1 and {n}",
            )
        uneven = n % m != 0 if cfg.sectors is not None else n % cfg.k != 0
        if cfg.strict_pooling and uneven:
            divisors = [d for d in range(1, n + 1) if n % d == 0]
            raise input_error(
                None,
                field,
                f"{what} does not divide the beam count {n} and strict pooling was asked for",
                f"use one of {divisors} or set strict_pooling to false (uneven windows, see docs/env.md)",
            )
        self._starts = pool_starts(n, m)
        self._pooled = np.empty(m, np.float64)
        return m

    @property
    def windows(self) -> list[tuple[int, int]]:
        """Beam index range [start, stop) of each sector, right to left."""
        stops = [*self._starts[1:].tolist(), self.n_beams]
        return list(zip(self._starts.tolist(), stops, strict=True))

    def _min_pool(self, ranges: FloatArray) -> FloatArray:
        np.minimum.reduceat(ranges, self._starts, out=self._pooled)  # eq. (2)
        return self._pooled


class LN(_Pooled):
    """Min-pooled ranges divided by L_max, eq. (2) then LN(y) = y / L_max."""

    kind = "ln"

    def _scan_bounds(self) -> tuple[float, float]:
        return 0.0, 1.0

    def _scan_features(self, ranges: FloatArray, out: ObsArray) -> None:
        np.multiply(self._min_pool(ranges), self._inv_range_max, out=out)


class Rec(_Pooled):
    """Min-pooled ranges through Rec(y) = 1/(y − j), eq. (3)."""

    kind = "rec"

    def __init__(
        self, config: ObservationConfig, scan: ScanGeometry, robot: VelocityLimits, backend: Backend = "numba"
    ) -> None:
        assert isinstance(config, RecConfig)
        if not config.j < scan.range_min:
            raise input_error(
                None,
                "observation.j",
                f"j={config.j} must be < L_min={scan.range_min} m (eq. 3 divides by y − j)",
                f"use a value below {scan.range_min}, e.g. 0.0",
            )
        self._j = config.j
        super().__init__(config, scan, robot, backend)

    def _scan_bounds(self) -> tuple[float, float]:
        return 0.0, 1.0 / (self.range_min - self._j)

    def _scan_features(self, ranges: FloatArray, out: ObsArray) -> None:
        pooled = self._min_pool(ranges)
        np.subtract(pooled, self._j, out=pooled)
        np.divide(1.0, pooled, out=out)  # eq. (3)

    def _kernel_mode(self) -> tuple[int, float]:
        return MIN_RECIPROCAL, self._j


class IPAPRec(_Pooled):
    """Min-pooled ranges y [m], eq. (2); the agent's IPAPRec layer applies 1/(y − j_learned)."""

    kind = "ipaprec"

    def _scan_bounds(self) -> tuple[float, float]:
        return 0.0, self.range_max

    def _scan_features(self, ranges: FloatArray, out: ObsArray) -> None:
        out[:] = self._min_pool(ranges)

    def _kernel_mode(self) -> tuple[int, float]:
        return MIN_SCALED, 1.0  # in metres


class PRSA(_Pooled):
    """Potential risk state augmentation: z_s = max_{i ∈ s} sin(β·θ_i)·η^{l_i}, eqs. (8)–(10).

    l_i is the raw range in metres, so with η = e^{-1} an obstacle 1 m straight
    ahead gives sin(90°)·e^{-1} ≈ 0.368 and the same obstacle at the edge of the field
    of view gives ≈ 0.
    """

    kind = "prsa"

    def __init__(
        self, config: ObservationConfig, scan: ScanGeometry, robot: VelocityLimits, backend: Backend = "numba"
    ) -> None:
        assert isinstance(config, PRSAConfig)
        self._eta = config.eta
        self._log_eta = math.log(config.eta)
        super().__init__(config, scan, robot, backend)
        self._weights = prsa_weights(self.n_beams, scan.fov_deg)
        self._h = np.empty(self.n_beams, np.float64)

    def _scan_bounds(self) -> tuple[float, float]:
        return 0.0, 1.0

    def _scan_features(self, ranges: FloatArray, out: ObsArray) -> None:
        h = self._h
        np.multiply(ranges, self._log_eta, out=h)
        np.exp(h, out=h)  # η^{l_i}
        np.multiply(h, self._weights, out=h)  # eq. (8)
        np.maximum.reduceat(h, self._starts, out=self._pooled)  # eq. (10)
        out[:] = self._pooled

    def _kernel_mode(self) -> tuple[int, float]:
        return MAX_THREAT, self._log_eta

    def threat(self, ranges: FloatArray) -> FloatArray:
        """h_i of eq. (8) for every beam (a copy; for figures and tests)."""
        return np.asarray(self._weights * np.power(self._eta, ranges), dtype=np.float64)


_STRATEGIES: dict[str, type[Observation]] = {cls.kind: cls for cls in (Raw, LN, Rec, IPAPRec, PRSA)}


def make_observation(
    config: str | Mapping[str, Any] | BaseModel,
    lidar: ScanGeometry | None = None,
    robot: VelocityLimits | None = None,
    backend: Backend = "numba",
) -> Observation:
    """Build the observation strategy for ``config`` (a name, a mapping or a config).

    Raises ``InputError`` naming the field and the allowed range for an unknown name,
    an out-of-range parameter, or a parameter that does not fit this LiDAR.
    """
    cfg = parse_observation_config(config)
    return _STRATEGIES[cfg.kind](cfg, lidar or ScanSpec(), robot or RobotLimits(), backend)
