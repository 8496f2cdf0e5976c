"""Checkpoint files: atomic, versioned, bound to a spec hash, and safe to load.

A checkpoint is one ``torch.save`` of a dict that holds only tensors, numbers, strings,
None and lists/tuples/dicts of those. Loading uses ``torch.load(weights_only=True)``,
whose unpickler refuses every global outside a small allow-list, so a crafted file (say
from a shared run store) cannot run code on the loading machine: it is refused with a
:class:`CheckpointError` instead.

Two kinds of file, both built by ``Trainer.checkpoint_payload`` and written by
:func:`write_file`. A *policy* file (``model/final.pt`` of every training run: what
``load_policy`` reads) holds the first block; a *resumable* checkpoint
(``ckpt_<step>.pt``) holds both blocks. ``tests/agents/test_checkpoint.py`` compares
this layout with what is written::

    format_version: int        # FORMAT_VERSION
    spec_hash: str             # the experiment spec (or agent config) it belongs to
    kind: str                  # "sac" | "irsac" | "td3"
    agent_config: dict         # the whole agent config (pydantic dump)
    dims: [obs_dim, act_dim]
    seed: int                  # the run seed
    threads: int               # torch threads: part of the determinism key
    counters: {global_step, n_updates, n_episodes, n_resets, next_checkpoint}
    agent: {networks, optimizers, log_alpha, torch generator, ...}
                               # or {actor} alone: an actor-only policy file (policy_only)
    ---- resumable checkpoints only
    buffer: {arrays as tensors, pos, size, rng state}
                               # + r_in and its unscored count (IntrinsicReplayBuffer)
    rng: {python, numpy_trainer, torch, env}
    trainer: {exact flag, episode log, running episode, metric accumulators}

Files are named ``ckpt_<global_step:012d>.pt``; writes go to a temporary file in the
same folder, are fsynced, then renamed over the final name (``os.replace`` is atomic on
POSIX), and only the newest ``keep_last_k`` are kept.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import re
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from prsa_cli.errors import CheckpointError

FORMAT_VERSION = 1
POLICY_SECTIONS = (  # a policy file holds these
    *("format_version", "spec_hash", "kind", "agent_config", "dims", "seed", "threads"),
    *("counters", "agent"),
)
RESUME_SECTIONS = ("buffer", "rng", "trainer")  # a resumable checkpoint adds these
_NAME = re.compile(r"^ckpt_(\d{12})\.pt$")


def checkpoint_name(step: int) -> str:
    return f"ckpt_{step:012d}.pt"


def list_checkpoints(directory: str | Path) -> list[Path]:
    """Checkpoints in ``directory``, oldest first (by step)."""
    d = Path(directory)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def latest_checkpoint(directory: str | Path) -> Path | None:
    """The newest checkpoint in ``directory``, or None."""
    found = list_checkpoints(directory)
    return found[-1] if found else None


# ---- conversion to the plain, weights-only-loadable form ---------------------------------


def to_plain(obj: Any) -> Any:
    """numpy arrays → tensors, numpy scalars → Python numbers, containers recursively."""
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(to_plain(v) for v in obj)
    return obj


def to_numpy(t: Any) -> np.ndarray[Any, Any]:
    """A stored array (tensor) back to numpy."""
    if isinstance(t, torch.Tensor):
        return t.numpy()
    return np.asarray(t)


def policy_only(payload: dict[str, Any]) -> dict[str, Any]:
    """The policy sections of ``payload`` with the agent reduced to its actor: all that the
    deterministic evaluation policy needs (what a run bundle carries by default)."""
    out = {k: payload[k] for k in POLICY_SECTIONS if k in payload}
    out["agent"] = {"actor": payload["agent"]["actor"]}
    return out


# ---- writing -------------------------------------------------------------------------


def write_file(final: Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (with ``format_version``) atomically as ``final``: a temp file in the
    same folder, fsynced, renamed over ``final``, then the folder fsynced."""
    d = final.parent
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / f".{final.name}.{os.getpid()}.tmp"
    body = {"format_version": FORMAT_VERSION, **to_plain(payload)}
    try:
        with tmp.open("wb") as f:
            torch.save(body, f)
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(final)  # atomic rename (os.replace) on POSIX
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _fsync_dir(d)
    return final


def save_checkpoint(directory: str | Path, step: int, payload: dict[str, Any], keep_last_k: int = 3) -> Path:
    """Write ``payload`` atomically as ``directory/ckpt_<step>.pt``; keep the newest K."""
    if keep_last_k < 1:
        raise ValueError("keep_last_k must be >= 1")
    d = Path(directory)
    final = write_file(d / checkpoint_name(step), payload)
    for old in list_checkpoints(d)[:-keep_last_k]:
        with contextlib.suppress(FileNotFoundError):
            old.unlink()
    for stale in d.glob(".ckpt_*.tmp"):  # left by a writer killed mid-write
        if not stale.name.endswith(f".{os.getpid()}.tmp"):
            with contextlib.suppress(FileNotFoundError):
                stale.unlink()
    return final


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ---- reading -------------------------------------------------------------------------


def load_checkpoint(path: str | Path, *, spec_hash: str | None = None, force: bool = False) -> dict[str, Any]:
    """Load a checkpoint without executing anything from it.

    Raises :class:`CheckpointError` for a missing, truncated, corrupt or unsafe file, and,
    unless ``force``, for an unknown format version or a different ``spec_hash``.
    """
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(
            f"{p}: no such checkpoint file. Fix: pass an existing ckpt_*.pt file or run folder."
        )
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickle protocols; we refuse them anyway
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{p}: refused to load: the file contains objects other than tensors and plain data "
            f"(weights-only loading rejected it: {_first_line(exc)}). A prsa checkpoint never does; "
            "this file may have been crafted to run code. It was not executed."
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError, KeyError) as exc:
        raise CheckpointError(
            f"{p}: the checkpoint is truncated or corrupt ({type(exc).__name__}: {_first_line(exc)}). "
            "Fix: resume from an earlier checkpoint in the same folder (the newest K are kept)."
        ) from None
    if not isinstance(payload, dict) or "format_version" not in payload:
        raise CheckpointError(f"{p}: not a prsa checkpoint (no format_version field).")
    version = payload["format_version"]
    if version != FORMAT_VERSION and not force:
        raise CheckpointError(
            f"{p}: checkpoint format version {version!r} is not the supported version {FORMAT_VERSION}. "
            "Fix: resume it with the prsa version that wrote it, or force loading (force=True / --force) "
            "at your own risk."
        )
    stored = payload.get("spec_hash")
    if spec_hash is not None and stored != spec_hash and not force:
        raise CheckpointError(
            f"{p}: the checkpoint was written for spec hash {stored!r}, but this run's spec hash is "
            f"{spec_hash!r}: the agent, env or hyper-parameters differ. Fix: resume with the original "
            "spec, or force loading (force=True / --force) if the change is intended."
        )
    return payload


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:300] if text else type(exc).__name__
