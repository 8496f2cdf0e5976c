"""Learning agents: SAC, IRSAC (SAC + ICM), TD3 / ITD3-CLN, the IPAPRec layer, replay
buffers, checkpoints and the generic trainer.

Import-light: this package module pulls in only the pydantic configs. The rest lives in
its modules (``trainer``, ``sac``, ``td3``, ``icm``, ``networks``, ``optim``, ``buffer``,
``checkpoint``, ``resume``), which import torch. See ``docs/agents.md``.
"""

from __future__ import annotations

from prsa_cli.agents.config import AgentConfig, AnyAgentConfig, IRSACConfig, SACConfig, TD3Config

__all__ = ["AgentConfig", "AnyAgentConfig", "IRSACConfig", "SACConfig", "TD3Config"]
