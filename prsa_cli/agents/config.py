"""Configs of the learning agents: SAC, IRSAC (SAC + ICM) and TD3 (optionally with CLN).

Import-light on purpose (pydantic only, no torch), so the experiment spec can compose
these models into a discriminated union on ``kind`` without paying for torch::

    AgentConfig = Annotated[SACConfig | IRSACConfig | TD3Config, Field(discriminator="kind")]

Every number has a range. Defaults that the paper does not print (its Table 2 and Fig. 4
are missing from our copy) are our choices; ``docs/agents.md`` says why for each.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    TypeAdapter,
    model_serializer,
    model_validator,
)

HiddenSizes = Annotated[
    tuple[Annotated[int, Field(gt=0, le=8192)], ...],
    Field(min_length=1, max_length=8, description="widths of the hidden layers, e.g. [256, 256]"),
]
LidarSlice = Annotated[
    tuple[Annotated[int, Field(ge=0)], Annotated[int, Field(gt=0)]],
    Field(description="[start, stop) of the observation entries that hold the pooled LiDAR values"),
]


class _AgentBase(BaseModel):
    """Fields shared by every off-policy agent here (one env, replay buffer, Polyak targets)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # 128×2 by measurement on `train` (docs/learning.md): it learnt as fast per env step as
    # 256×2 and runs ≈ 1.5× faster, which is what fits the 45-minute budget per seed
    actor_hidden: HiddenSizes = (128, 128)
    critic_hidden: HiddenSizes = (128, 128)
    batch_size: int = Field(256, gt=0, le=1_000_000)  # SAC and IRSAC: 128, see _SACFields
    gamma: float = Field(0.99, ge=0.0, le=1.0, description="discount factor γ")
    tau: float = Field(0.005, gt=0.0, le=1.0, description="Polyak factor: target ← (1-τ)·target + τ·online")
    buffer_size: int = Field(1_000_000, gt=0, le=100_000_000)
    learning_starts: int = Field(
        1_000, ge=0, description="env steps of uniform random actions before the first update"
    )
    # One update per 2 env steps by measurement on `train` (docs/learning.md): the update is
    # ≈ 98 % of a step's time, so this doubles the env steps per minute, and on the seed that
    # ended at 89 % with one update per step it reached 95-96 % within the same 45 minutes
    train_every: int = Field(2, gt=0, le=10_000, description="env steps between update phases")
    gradient_steps: int = Field(1, gt=0, le=10_000, description="gradient updates per update phase")
    threads: int = Field(1, gt=0, le=256, description="torch intra-op threads (part of the determinism key)")
    log_every: int = Field(100, gt=0, description="gradient updates per averaged metrics record")

    @model_validator(mode="after")
    def _check_batch_fits(self) -> _AgentBase:
        if self.batch_size > self.buffer_size:
            raise ValueError(f"batch_size ({self.batch_size}) exceeds buffer_size ({self.buffer_size})")
        return self


class _SACFields(_AgentBase):
    # batch 128 and lr 1e-3 by measurement on `train` (docs/agents.md "Time to a policy"):
    # IRSAC reached SR 0.9 in 40-60k env steps on 3 of 3 seeds, at ≈ 0.55× the
    # update time of batch 256 with lr 3e-4, which needed 80k
    batch_size: int = Field(128, gt=0, le=1_000_000)
    lr_actor: float = Field(1e-3, gt=0.0, le=1.0)
    lr_critic: float = Field(1e-3, gt=0.0, le=1.0)
    lr_alpha: float = Field(3e-4, gt=0.0, le=1.0)
    alpha_init: float = Field(1.0, gt=0.0, le=1e3, description="initial entropy temperature α")
    autotune_alpha: bool = Field(True, description="learn α towards the target entropy")
    target_entropy: float | None = Field(
        None, ge=-1e3, le=1e3, description="target entropy; None means -|A| (SAC default)"
    )
    ipaprec: bool = Field(False, description="apply the IPAPRec layer h = 1/(x + α) to lidar_slice")
    ipaprec_alpha_init: float = Field(1.0, ge=1e-8, le=1e3, description="initial IPAPRec offset α [m]")
    lidar_slice: LidarSlice | None = None

    @model_validator(mode="after")
    def _check_ipaprec(self) -> _SACFields:
        if self.ipaprec and self.lidar_slice is None:
            raise ValueError("ipaprec=true needs lidar_slice = [start, stop) of the pooled ranges in the obs")
        if self.lidar_slice is not None and self.lidar_slice[0] >= self.lidar_slice[1]:
            raise ValueError(f"lidar_slice {list(self.lidar_slice)} is empty: start must be < stop")
        return self


class SACConfig(_SACFields):
    """Soft Actor-Critic (paper eqs. 4-7), optionally with the IPAPRec input layer."""

    kind: Literal["sac"] = "sac"


class IRSACConfig(_SACFields):
    """SAC plus the Intrinsic Curiosity Module (paper section 4.3, eqs. 20-23; Algorithm 1)."""

    kind: Literal["irsac"] = "irsac"
    icm_lambda: float = Field(0.1, ge=0.0, le=1e3, description="λ in r_in = λ/2·‖φ̂' - φ'‖² (eq. 22)")
    icm_sigma: float = Field(0.2, ge=0.0, le=1.0, description="σ in σ·L_FM + (1-σ)·L_IM (eq. 23)")
    lr_icm: float = Field(1e-3, gt=0.0, le=1.0)
    icm_batch_size: int | None = Field(
        32,  # of the 128 rows: −2.5 ms per update at 128 units, SR unchanged (docs/agents.md)
        gt=0,
        le=1_000_000,
        description="rows of each batch the ICM's losses are estimated on (r_in still covers the "
        "whole batch); None: the whole batch",
    )
    icm_feature_hidden: HiddenSizes = (512, 256)
    icm_feature_dim: int = Field(64, gt=0, le=8192)
    icm_inverse_hidden: int = Field(256, gt=0, le=8192)
    icm_forward_hidden: int = Field(128, gt=0, le=8192)
    intrinsic_at: Literal["update", "collection"] = Field(
        "update",
        description="when r_in (eq. 22) is computed: 'update' (the paper) from the current ICM on every "
        "sampled batch; 'collection' (a deviation for speed, docs/agents.md) once per transition, from "
        "the ICM as it is when the transition is stored, kept in the replay buffer beside r_ex",
    )

    @model_serializer(mode="wrap")
    def _omit_default_intrinsic_at(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # added after the first runs: left out at its default, so every older spec hash stays valid
        data: dict[str, Any] = handler(self)
        if data.get("intrinsic_at") == "update":
            data.pop("intrinsic_at", None)
        return data


class TD3Config(_AgentBase):
    """TD3 (twin critics, delayed policy updates, target smoothing); ``cln`` adds the
    channel-based convolutional laser network, ``n_step`` and ``prioritized`` the replay
    options of ITD3-CLN."""

    kind: Literal["td3"] = "td3"
    lr_actor: float = Field(3e-4, gt=0.0, le=1.0)
    lr_critic: float = Field(3e-4, gt=0.0, le=1.0)
    policy_delay: int = Field(2, gt=0, le=1000)
    exploration_noise: float = Field(0.1, ge=0.0, le=10.0, description="std of the acting noise")
    target_noise: float = Field(0.2, ge=0.0, le=10.0, description="std of the target-policy smoothing")
    target_noise_clip: float = Field(0.5, ge=0.0, le=10.0)
    cln: bool = Field(False, description="1-D conv encoder over lidar_slice before the MLPs")
    cln_channels: HiddenSizes = (16, 32)
    cln_kernel: int = Field(5, gt=0, le=64)
    cln_stride: int = Field(2, gt=0, le=64)
    lidar_slice: LidarSlice | None = None
    n_step: int = Field(1, gt=0, le=100, description="n-step returns")
    prioritized: bool = Field(False, description="proportional prioritized replay")
    per_alpha: float = Field(0.6, ge=0.0, le=1.0)
    per_beta: float = Field(0.4, ge=0.0, le=1.0, description="initial IS exponent, annealed to 1")
    per_beta_steps: int = Field(100_000, gt=0, description="updates over which β anneals to 1")
    per_eps: float = Field(1e-6, gt=0.0, le=1.0)
    layer_norm: bool = Field(False, description="LayerNorm before each hidden ReLU of actor and critics")
    actor_preact_penalty: float = Field(
        0.0, ge=0.0, le=1e3, description="c in the actor loss -Q_1 + c·mean(u²), u the action before tanh"
    )

    @model_validator(mode="after")
    def _check_cln(self) -> TD3Config:
        if self.cln and self.lidar_slice is None:
            raise ValueError("cln=true needs lidar_slice = [start, stop) of the LiDAR values in the obs")
        if self.lidar_slice is not None and self.lidar_slice[0] >= self.lidar_slice[1]:
            raise ValueError(f"lidar_slice {list(self.lidar_slice)} is empty: start must be < stop")
        return self


AgentConfig = Annotated[SACConfig | IRSACConfig | TD3Config, Field(discriminator="kind")]
"""The discriminated union the experiment spec embeds."""

AnyAgentConfig = SACConfig | IRSACConfig | TD3Config
_CONFIG_ADAPTER: TypeAdapter[AnyAgentConfig] = TypeAdapter(AgentConfig)


def config_from_dict(data: Mapping[str, Any]) -> AnyAgentConfig:
    """Parse an agent config (the discriminated union on ``kind``); missing fields default."""
    return _CONFIG_ADAPTER.validate_python(dict(data))


def stored_config(data: Mapping[str, Any]) -> AnyAgentConfig:
    """The agent config a checkpoint stored, as what it was trained with.

    A checkpoint holds the whole config, so a field it lacks predates that field:
    ``compile`` (removed: it never changed results) is dropped, and an IRSAC config without
    ``icm_batch_size`` used the whole batch for the ICM (None), whatever today's default.
    """
    doc = {k: v for k, v in data.items() if k != "compile"}
    if doc.get("kind") == "irsac":
        doc.setdefault("icm_batch_size", None)
    return config_from_dict(doc)


__all__ = [
    "AgentConfig",
    "AnyAgentConfig",
    "IRSACConfig",
    "SACConfig",
    "TD3Config",
    "config_from_dict",
    "stored_config",
]
