"""Checkpoint files: atomic keep-last-K, refusal of unsafe/corrupt/foreign files."""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from prsa_cli.agents import checkpoint as ckpt
from prsa_cli.errors import CheckpointError


class _Touch:
    """Pickles to a call of Path.touch(marker): unpickling it would run code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[Path]]:
        return (Path.touch, (self.marker,))


def test_plain_payload_round_trips_with_big_ints_and_rng_states(tmp_path: Path) -> None:
    import random

    gen = np.random.default_rng(5)
    payload = {
        "spec_hash": "abc",
        "x": np.arange(3, dtype=np.float32),
        "rng": gen.bit_generator.state,
        "py": random.getstate(),
        "t": torch.get_rng_state(),
    }
    path = ckpt.save_checkpoint(tmp_path, 7, payload)
    out = ckpt.load_checkpoint(path, spec_hash="abc")
    assert out["format_version"] == ckpt.FORMAT_VERSION
    np.testing.assert_array_equal(out["x"].numpy(), [0, 1, 2])
    assert out["rng"] == gen.bit_generator.state  # 128-bit ints survive
    assert out["py"] == random.getstate()
    assert torch.equal(out["t"], torch.get_rng_state())


def test_keep_last_k_and_latest(tmp_path: Path) -> None:
    for step in (10, 20, 30, 40):
        ckpt.save_checkpoint(tmp_path, step, {"spec_hash": "h"}, keep_last_k=2)
    names = [p.name for p in ckpt.list_checkpoints(tmp_path)]
    assert names == ["ckpt_000000000030.pt", "ckpt_000000000040.pt"]
    assert ckpt.latest_checkpoint(tmp_path) == tmp_path / "ckpt_000000000040.pt"
    assert not list(tmp_path.glob("*.tmp"))


def test_stale_temp_file_of_a_killed_writer_is_ignored_and_cleaned(tmp_path: Path) -> None:
    (tmp_path / ".ckpt_000000000050.pt.123456.tmp").write_bytes(b"half a file")
    ckpt.save_checkpoint(tmp_path, 60, {"spec_hash": "h"})
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt_000000000060.pt"]


@pytest.mark.parametrize("legacy_format", [False, True])
def test_crafted_checkpoint_is_refused_without_running_code(tmp_path: Path, legacy_format: bool) -> None:
    # the payload is live: plain pickle would run it
    probe = tmp_path / "probe_marker"
    pickle.loads(pickle.dumps(_Touch(probe)))
    assert probe.exists()

    marker = tmp_path / "pwned_marker"
    evil = tmp_path / "ckpt_000000000001.pt"
    torch.save(
        {"format_version": 1, "spec_hash": "h", "agent": _Touch(marker)},
        evil,
        _use_new_zipfile_serialization=not legacy_format,
    )
    assert not marker.exists()
    with pytest.raises(CheckpointError, match="refused"):
        ckpt.load_checkpoint(evil, spec_hash="h")
    assert not marker.exists()


def test_raw_pickle_file_is_refused_without_running_code(tmp_path: Path) -> None:
    marker = tmp_path / "pwned_marker"
    evil = tmp_path / "evil.pt"
    evil.write_bytes(pickle.dumps({"format_version": 1, "x": _Touch(marker)}))
    with pytest.raises(CheckpointError):
        ckpt.load_checkpoint(evil)
    assert not marker.exists()


def test_truncated_and_garbage_files_raise_clear_errors(tmp_path: Path) -> None:
    good = ckpt.save_checkpoint(tmp_path, 1, {"spec_hash": "h", "w": torch.randn(1000)})
    data = good.read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        ckpt.load_checkpoint(cut)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00not a checkpoint at all")
    with pytest.raises(CheckpointError):
        ckpt.load_checkpoint(junk)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        ckpt.load_checkpoint(tmp_path / "missing.pt")


def test_not_a_prsa_checkpoint(tmp_path: Path) -> None:
    p = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, p)
    with pytest.raises(CheckpointError, match="not a prsa checkpoint"):
        ckpt.load_checkpoint(p)


def test_version_and_spec_hash_are_checked_unless_forced(tmp_path: Path) -> None:
    p = ckpt.save_checkpoint(tmp_path, 1, {"spec_hash": "aaaa"})
    with pytest.raises(CheckpointError, match=r"spec hash 'aaaa'.*'bbbb'"):
        ckpt.load_checkpoint(p, spec_hash="bbbb")
    assert ckpt.load_checkpoint(p, spec_hash="bbbb", force=True)["spec_hash"] == "aaaa"

    future = tmp_path / "future.pt"
    buf = io.BytesIO()
    torch.save({"format_version": 99, "spec_hash": "aaaa"}, buf)
    future.write_bytes(buf.getvalue())
    with pytest.raises(CheckpointError, match="format version 99"):
        ckpt.load_checkpoint(future, spec_hash="aaaa")
    assert ckpt.load_checkpoint(future, spec_hash="aaaa", force=True)["format_version"] == 99
    assert zipfile.is_zipfile(future)


def _documented_layout() -> tuple[list[str], list[str]]:
    """The top-level keys of the layout block in checkpoint.py's docstring: (policy, resume)."""
    import re

    doc = ckpt.__doc__ or ""
    block = doc.split("::", 1)[1]
    policy_part, resume_part = block.split("---- resumable checkpoints only", 1)
    key = re.compile(r"^    ([a-z_]+): ", re.M)
    return key.findall(policy_part), key.findall(resume_part)


def test_the_documented_layout_is_what_is_written(tmp_path: Path) -> None:
    from prsa_cli.agents.config import SACConfig
    from prsa_cli.agents.trainer import Trainer
    from tests.agents.toy_env import ToyEnv

    policy_doc, resume_doc = _documented_layout()
    assert policy_doc == list(ckpt.POLICY_SECTIONS) and resume_doc == list(ckpt.RESUME_SECTIONS)
    cfg = SACConfig(actor_hidden=(8,), critic_hidden=(8,), batch_size=4, buffer_size=50, learning_starts=5)
    trainer = Trainer(ToyEnv, cfg, seed=0, total_steps=20, checkpoint_dir=tmp_path / "ckpt")
    trainer.run()
    resumable = ckpt.load_checkpoint(ckpt.latest_checkpoint(tmp_path / "ckpt"))  # type: ignore[arg-type]
    assert list(resumable) == [*policy_doc, *resume_doc]
    policy_file = ckpt.write_file(tmp_path / "final.pt", trainer.checkpoint_payload(resumable=False))
    assert list(ckpt.load_checkpoint(policy_file)) == policy_doc
    counters = resumable["counters"]
    assert set(counters) == {"global_step", "n_updates", "n_episodes", "n_resets", "next_checkpoint"}
