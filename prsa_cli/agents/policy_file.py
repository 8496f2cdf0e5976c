"""Policy files: a trained actor as weights only, with everything needed to rebuild its env.

A policy file is one safetensors file (``NAME.safetensors``): the actor's tensors, and in
the header's metadata a JSON document ``prsa_policy``::

    format: "prsa-policy", version: 1
    kind, agent_config, dims [obs, act]      the agent (as in a checkpoint)
    action_low, action_high                  the env's action bounds it was trained with [m/s, rad/s]
    run_spec                                 the resolved spec of the training run (env, observation,
                                             reward, algorithm, training, evaluation)
    spec_hash, source_run                    where it came from

Loading never unpickles anything (safetensors holds raw tensors and a JSON header), so a
crafted file can at worst be refused. :func:`load_policy_file` checks the observation and
action spaces of the env it is used in and refuses a misfit with an :class:`InputError`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.errors import InputError

if TYPE_CHECKING:
    import gymnasium as gym

    from prsa_cli.agents.trainer import AgentPolicy

POLICY_FORMAT = "prsa-policy"
POLICY_VERSION = 1
METADATA_KEY = "prsa_policy"
SUFFIX = ".safetensors"


@dataclass(frozen=True)
class PolicyFile:
    """A policy file, read and checked (its tensors not yet in a network)."""

    path: Path
    kind: str
    agent_config: dict[str, Any]
    dims: tuple[int, int]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    run_spec: dict[str, Any]
    spec_hash: str
    source_run: str
    actor: dict[str, np.ndarray[Any, Any]]

    @property
    def observation(self) -> dict[str, Any]:
        return dict(self.run_spec["configuration"]["observation"])


def write_policy_file(
    path: Path,
    payload: dict[str, Any],
    *,
    run_spec: dict[str, Any],
    action_low: list[float],
    action_high: list[float],
    source_run: str,
) -> Path:
    """Write the actor of checkpoint ``payload`` (a policy or resumable checkpoint) as a policy file."""
    from safetensors.numpy import save

    from prsa_cli.fileio import atomic_write

    actor = {k: v.detach().cpu().contiguous().numpy() for k, v in payload["agent"]["actor"].items()}
    meta = {
        "format": POLICY_FORMAT,
        "version": POLICY_VERSION,
        "kind": payload["kind"],
        "agent_config": payload["agent_config"],
        "dims": list(payload["dims"]),
        "action_low": [float(x) for x in action_low],
        "action_high": [float(x) for x in action_high],
        "run_spec": run_spec,
        "spec_hash": payload.get("spec_hash", ""),
        "source_run": source_run,
    }
    return atomic_write(path, save(actor, metadata={METADATA_KEY: json.dumps(meta, sort_keys=True)}))


def _refuse(path: Path, problem: str, fix: str) -> InputError:
    return InputError(f"policy file {path}: {problem}. Nothing was loaded from it. Fix: {fix}.")


def read_policy_file(path: Path) -> PolicyFile:
    """Read and check a policy file; any malformed or foreign file is an :class:`InputError` (exit 2)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    if not path.is_file():
        raise InputError(
            f"policy file {path}: no such file. Fix: name a shipped policy (prsa policies list) or a file."
        )
    data = path.read_bytes()
    fix = "give a .safetensors policy written by prsa (prsa policies add, prsa export-policy)"
    if data[:2] == b"PK" or data[:1] == b"\x80":
        raise _refuse(path, "it is a pickle or a torch checkpoint, which could run code when loaded", fix)
    try:
        from safetensors import safe_open

        with safe_open(str(path), framework="numpy") as handle:
            metadata = handle.metadata() or {}
        tensors = load(data)
    except (SafetensorError, OSError, ValueError) as exc:
        raise _refuse(
            path, f"not a safetensors file ({str(exc).splitlines()[0] if str(exc) else exc})", fix
        ) from None
    try:
        meta = json.loads(metadata[METADATA_KEY])
    except (KeyError, json.JSONDecodeError):
        raise _refuse(
            path, f"its header has no '{METADATA_KEY}' metadata: it is not a prsa policy", fix
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise _refuse(path, "its metadata does not say format 'prsa-policy'", fix)
    if meta.get("version") != POLICY_VERSION:
        raise _refuse(
            path, f"policy format version {meta.get('version')!r}; this prsa reads {POLICY_VERSION}", fix
        )
    try:
        return PolicyFile(
            path=path,
            kind=str(meta["kind"]),
            agent_config=dict(meta["agent_config"]),
            dims=(int(meta["dims"][0]), int(meta["dims"][1])),
            action_low=tuple(float(x) for x in meta["action_low"]),
            action_high=tuple(float(x) for x in meta["action_high"]),
            run_spec=dict(meta["run_spec"]),
            spec_hash=str(meta.get("spec_hash", "")),
            source_run=str(meta.get("source_run", "")),
            actor=dict(tensors),
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise _refuse(path, f"its metadata is incomplete ({type(exc).__name__}: {exc})", fix) from None


def load_policy_file(policy: PolicyFile, env: gym.Env[Any, Any]) -> AgentPolicy:
    """The deterministic evaluation policy of ``policy`` in ``env``; a misfit is refused (exit 2)."""
    import torch

    from prsa_cli.agents.config import stored_config
    from prsa_cli.agents.factory import build_agent
    from prsa_cli.agents.trainer import AgentPolicy

    obs_space, act_space = env.observation_space, env.action_space
    dims = (int(obs_space.shape[0]), int(act_space.shape[0]))  # type: ignore[index]
    if dims != policy.dims:
        raise _refuse(
            policy.path,
            f"it expects observations of {policy.dims[0]} values and {policy.dims[1]} actions, but the env "
            f"gives {dims[0]} and {dims[1]} (observation kind here: {_kind_of(env)}, the policy's: "
            f"{policy.observation.get('kind')})",
            "evaluate it with the observation it was trained with (the default of prsa eval --model), "
            "or on a LiDAR with the same beam count",
        )
    low, high = np.asarray(act_space.low, np.float64), np.asarray(act_space.high, np.float64)  # type: ignore[attr-defined]
    if not (np.allclose(low, policy.action_low) and np.allclose(high, policy.action_high)):
        raise _refuse(
            policy.path,
            f"it was trained for actions in [{list(policy.action_low)}, {list(policy.action_high)}] "
            f"(v [m/s], w [rad/s]) but the env's are [{low.tolist()}, {high.tolist()}]",
            "use the robot limits it was trained with",
        )
    agent = build_agent(stored_config(policy.agent_config), *dims, seed=0)
    actor = agent.modules["actor"]
    try:
        actor.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in policy.actor.items()})
    except RuntimeError as exc:
        raise _refuse(
            policy.path,
            f"its tensors do not fit its own agent config ({str(exc).splitlines()[0]})",
            "write the file again",
        ) from None
    return AgentPolicy(agent, act_space)  # type: ignore[arg-type]


def _kind_of(env: gym.Env[Any, Any]) -> str:
    strategy = getattr(env.unwrapped, "obs_strategy", None)
    config = getattr(strategy, "config", None)
    return str(getattr(config, "kind", type(strategy).__name__ if strategy is not None else "?"))
