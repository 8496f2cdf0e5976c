"""The spec hash of every configuration of experiments.toml is pinned: refactoring the spec
code must not change what a run is (trained runs are found, and skipped, by this hash)."""

from __future__ import annotations

import json
from pathlib import Path

from tests.experiments.spec_hash_pins import spec_hashes

PINS = Path(__file__).with_name("spec_hashes.json")


def test_every_spec_hash_of_experiments_toml_is_unchanged() -> None:
    pinned = json.loads(PINS.read_text())
    current = spec_hashes()
    assert len(pinned) >= 40  # every experiment x configuration x seed
    changed = {k: (pinned.get(k), v) for k, v in current.items() if pinned.get(k) != v}
    assert set(current) == set(pinned), "runs added or removed: regenerate the pins on purpose"
    assert changed == {}, (
        "spec hashes changed (pinned, now); if a new default is meant, regenerate with "
        "`python -m tests.experiments.spec_hash_pins > tests/experiments/spec_hashes.json`"
    )


def test_a_world_file_counts_by_its_content_not_its_path(tmp_path: Path) -> None:
    import shutil

    from prsa_cli.tracking.params import location_free

    maps = Path(__file__).resolve().parents[1] / "data" / "maps" / "mrpb_room02"
    copy = tmp_path / "elsewhere"
    shutil.copytree(maps, copy)
    here = location_free({"world": {"kind": "file", "path": str(maps / "map.yaml")}})
    there = location_free({"world": {"kind": "file", "path": str(copy / "map.yaml")}})
    assert here == there and here["world"]["path"].startswith("sha256:")
    image = bytearray((copy / "map.pgm").read_bytes())
    image[len(image) // 2] ^= 0xFF  # one pixel changed
    (copy / "map.pgm").write_bytes(bytes(image))
    assert location_free({"world": {"kind": "file", "path": str(copy / "map.yaml")}}) != here
