"""The configs of the observation strategies (:mod:`prsa_cli.env.observations`), one per ``kind``.

Each is a frozen pydantic model with ``extra="forbid"``; ``ObservationConfig`` is their
union, discriminated by ``kind``. They import only pydantic, so experiment specs can
compose them cheaply.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, model_validator

from prsa_cli.env.configs import parse_config

ETA_PAPER = math.exp(-1.0)  # [-] distance-processing parameter η of eq. (8), section 4.2.1


class _ObservationConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    goal_distance_max: float = Field(
        10.0, gt=0.0, description="[m] d_g is divided by this and clipped to 1 (must be > 0)"
    )
    obstacle_state: bool = Field(
        False, description="append the nearest scan return (d_o, φ_o); the paper does so for PRSA only"
    )


class PooledConfig(_ObservationConfig):
    k: int = Field(5, ge=1, description="pooling window size in beams, eq. (2)/(10) (must be >= 1)")
    sectors: int | None = Field(
        None, ge=1, description="number of pooled values m; default ⌈n_beams / k⌉ (must be >= 1)"
    )
    strict_pooling: bool = Field(
        False,
        description="refuse beam counts that the window does not divide instead of using uneven windows",
    )

    @model_validator(mode="after")
    def _k_or_sectors(self) -> PooledConfig:
        if self.sectors is not None and "k" in self.model_fields_set:
            raise ValueError("set either 'k' (window size) or 'sectors' (output size), not both")
        return self


class RawConfig(_ObservationConfig):
    """``raw``: all n ranges divided by L_max, plus goal and velocity."""

    kind: Literal["raw"] = "raw"


class LNConfig(PooledConfig):
    """``ln``: min-pooled ranges (eq. 2) divided by L_max, plus goal and velocity."""

    kind: Literal["ln"] = "ln"


class RecConfig(PooledConfig):
    """``rec``: min-pooled ranges through 1/(y − j), eq. (3), plus goal and velocity."""

    kind: Literal["rec"] = "rec"
    j: float = Field(0.0, description="[m] offset of eq. (3); must be < L_min of the LiDAR")


class IPAPRecConfig(PooledConfig):
    """``ipaprec``: min-pooled ranges in metres; the learnable 1/(y − j) lives in the agent."""

    kind: Literal["ipaprec"] = "ipaprec"


class PRSAConfig(PooledConfig):
    """``prsa``: max-pooled h_i = sin(β·θ_i)·η^{l_i} (eqs. 8–10), goal, nearest obstacle, velocity."""

    kind: Literal["prsa"] = "prsa"
    eta: float = Field(ETA_PAPER, gt=0.0, lt=1.0, description="[1/m as a base] η of eq. (8), in (0, 1)")
    obstacle_state: bool = True


ObservationConfig = Annotated[
    RawConfig | LNConfig | RecConfig | IPAPRecConfig | PRSAConfig, Field(discriminator="kind")
]
OBSERVATION_CONFIGS: dict[str, type[BaseModel]] = {
    "raw": RawConfig,
    "ln": LNConfig,
    "rec": RecConfig,
    "ipaprec": IPAPRecConfig,
    "prsa": PRSAConfig,
}
_ADAPTER: TypeAdapter[ObservationConfig] = TypeAdapter(ObservationConfig)


def parse_observation_config(
    value: str | Mapping[str, Any] | BaseModel, source: str | Path | None = None
) -> ObservationConfig:
    """A name, a mapping with ``kind`` or a config model -> validated config (else ``InputError``)."""
    return parse_config(value, _ADAPTER, OBSERVATION_CONFIGS, "observation", source)
