"""``prsa worlds`` and ``prsa bench sim`` through the CLI, including every bad-input case (exit code 2)."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from typer.testing import CliRunner

from prsa_cli.cli.app import app

runner = CliRunner()


def run(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, list(args))
    text = res.stdout
    with contextlib.suppress(ValueError):  # stderr mixed into stdout
        text += res.stderr
    return res.exit_code, text


def test_cli_modules_stay_light() -> None:
    """``prsa --help`` must not import the simulator's heavy dependencies."""
    code = (
        "import sys, prsa_cli.cli.app; print(sorted({'pymunk', 'numba', 'PIL', 'numpy'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_worlds_list_table_and_json() -> None:
    code, out = run("worlds", "list")
    assert code == 0
    for name in ("train", "senv0", "senv1", "senv2", "senv3", "denv0"):
        assert name in out
    code, out = run("worlds", "list", "--json")
    assert code == 0
    rows = {r["name"]: r for r in json.loads(out)["worlds"]}
    assert rows["senv2"]["size_m"] == [8.0, 15.0] and rows["senv0"]["obstacles"] == 0
    assert rows["denv0"]["dynamic"] == 5 and rows["senv3"]["walls"] is False


def test_worlds_show_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "sub" / "denv0.png"
    code, text = run("worlds", "show", "denv0", "--out", str(out), "--tasks", "5")
    assert code == 0, text
    img = np.asarray(Image.open(out))
    assert img.shape[2] == 3 and max(img.shape[:2]) >= 790
    code, text = run("worlds", "show", "train", "--out", str(tmp_path / "t.png"), "--json")
    assert code == 0 and json.loads(text)["name"] == "train"


def test_worlds_show_and_check_a_shared_map(shared_maps: list[Path], tmp_path: Path) -> None:
    code, text = run("worlds", "show", str(shared_maps[0]), "--out", str(tmp_path / "m.png"))
    assert code == 0, text
    code, text = run("worlds", "check", str(shared_maps[0]), "--json")
    assert code == 0, text
    assert json.loads(text)["tasks"] == 100


def test_worlds_check_a_user_world_file(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(GOOD)
    code, text = run("worlds", "check", str(f))
    assert code == 0, text
    assert "ok: mine" in text


GOOD = """
name = "mine"
bounds = [0.0, 0.0, 8.0, 6.0]

[[obstacles]]
type = "box"
center = [4.0, 3.0]
size = [1.0, 1.0]

[[dynamic]]
type = "circle"
center = [2.0, 1.0]
radius = 0.3
speed = 0.2
direction_deg = 90

[[tasks]]
start = [1.0, 5.0]
heading_deg = -90
goal = [7.0, 1.0]
"""


def _map(tmp: Path, pixels: np.ndarray | None = None, **meta: object) -> Path:
    if pixels is None:
        pixels = np.full((40, 40), 254, dtype=np.uint8)
    Image.fromarray(pixels.astype(np.uint8), mode="L").save(tmp / "m.pgm")
    doc = {
        "image": "m.pgm",
        "resolution": 0.05,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **meta,
    }
    (tmp / "m.yaml").write_text(yaml.safe_dump(doc))
    return tmp / "m.yaml"


def _file(tmp: Path, name: str, text: str) -> Path:
    (tmp / name).write_text(text)
    return tmp / name


def _world(tmp: Path, text: str) -> Path:
    f = tmp / "w.toml"
    f.write_text(text)
    return f


WALLED_ROOM = """
bounds = [0.0, 0.0, 10.0, 4.0]
spawn_regions = [[0.5, 0.5, 3.5, 3.5]]
goal_regions = [[6.5, 0.5, 9.5, 3.5]]
[[obstacles]]
type = "segment"
a = [5.0, 0.0]
b = [5.0, 4.0]
"""


BAD_CASES: dict[str, tuple[Callable[[Path], Path], str, list[str]]] = {
    # case: (builder, command, words the message must contain)
    "missing image": (lambda t: _map(t, image="nowhere.pgm"), "show", ["m.yaml", "image", "does not exist"]),
    "zero resolution": (
        lambda t: _map(t, resolution=0.0),
        "show",
        ["m.yaml", "resolution", "greater than 0"],
    ),
    "negative resolution": (lambda t: _map(t, resolution=-0.05), "show", ["resolution", "greater than 0"]),
    "occupied_thresh > 1": (
        lambda t: _map(t, occupied_thresh=1.5),
        "show",
        ["occupied_thresh", "less than or equal to 1"],
    ),
    "free_thresh >= occupied": (lambda t: _map(t, free_thresh=0.8), "show", ["free_thresh", "must be below"]),
    "no free space": (lambda t: _map(t, np.zeros((30, 30))), "show", ["m.yaml", "image", "no free space"]),
    "unknown map mode": (lambda t: _map(t, mode="fancy"), "show", ["mode", "trinary"]),
    "empty map file": (lambda t: _file(t, "e.yaml", ""), "show", ["e.yaml", "empty"]),
    "no reachable pair": (
        lambda t: _world(t, WALLED_ROOM),
        "check",
        ["w.toml", "spawn_regions", "no reachable"],
    ),
    "start inside an obstacle": (
        lambda t: _world(t, GOOD.replace("start = [1.0, 5.0]", "start = [4.1, 3.2]")),
        "show",
        ["w.toml", "tasks[0].start", "inside an obstacle"],
    ),
    "start in collision distance": (
        lambda t: _world(t, GOOD.replace("start = [1.0, 5.0]", "start = [4.7, 3.0]")),
        "show",
        ["tasks[0].start", "collision"],
    ),
    "unreachable goal": (
        lambda t: _world(t, WALLED_ROOM + "[[tasks]]\nstart = [1.0, 1.0]\ngoal = [8.0, 2.0]\n"),
        "show",
        ["tasks[0].goal", "not reachable"],
    ),
    "NaN coordinate": (
        lambda t: _world(t, GOOD.replace("center = [4.0, 3.0]", "center = [nan, 3.0]")),
        "show",
        ["w.toml", "obstacles[0].center[0]", "finite"],
    ),
    "inf coordinate": (
        lambda t: _world(t, GOOD.replace("bounds = [0.0, 0.0, 8.0, 6.0]", "bounds = [0.0, 0.0, inf, 6.0]")),
        "show",
        ["bounds[2]", "finite"],
    ),
    "NaN in a map origin": (
        lambda t: _map(t, origin=[float("nan"), 0.0, 0.0]),
        "show",
        ["origin[0]", "finite"],
    ),
    "rotated map": (lambda t: _map(t, origin=[0.0, 0.0, 0.5]), "show", ["m.yaml", "origin", "rotated map"]),
    "unknown obstacle type": (
        lambda t: _world(t, GOOD.replace('type = "box"', 'type = "triangle"')),
        "show",
        ["w.toml", "obstacles[0].type", "unknown obstacle type 'triangle'", "segment, box"],
    ),
    "empty world file": (lambda t: _world(t, "# nothing here\n\n"), "show", ["w.toml", "empty"]),
    "unknown field": (
        lambda t: _world(t, GOOD.replace("radius = 0.3", "radios = 0.3")),
        "show",
        ["dynamic[0]", "radios"],
    ),
    "non-positive size": (
        lambda t: _world(t, GOOD.replace("size = [1.0, 1.0]", "size = [0.0, 1.0]")),
        "show",
        ["obstacles[0].size[0]", "greater than 0"],
    ),
    "non-convex polygon": (
        lambda t: _world(
            t, GOOD + '[[obstacles]]\ntype = "polygon"\nvertices = [[0,0],[2,0],[1,0.2],[2,2],[0,2]]\n'
        ),
        "show",
        ["obstacles[1]", "not convex"],
    ),
    "dynamic obstacle in a wall": (
        lambda t: _world(t, GOOD.replace("center = [2.0, 1.0]", "center = [4.0, 3.0]")),
        "show",
        ["dynamic[0].center", "overlaps"],
    ),
    "TOML syntax": (lambda t: _world(t, "bounds = [0, 0, 1"), "show", ["w.toml", "invalid TOML"]),
    "no such world": (lambda t: t / "nope.toml", "show", ["nope.toml", "no such world file"]),
    "unknown name": (lambda t: Path("senv9"), "show", ["unknown world 'senv9'", "train"]),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input_gives_one_clear_error_and_exit_code_2(case: str, tmp_path: Path) -> None:
    build, command, words = BAD_CASES[case]
    target = build(tmp_path)
    args = ["worlds", command, str(target)]
    if command == "show":
        args += ["--out", str(tmp_path / "out.png")]
    code, text = run(*args)
    assert code == 2, text
    assert "Traceback" not in text
    assert "error:" in text
    flat = " ".join(text.split())
    for w in words:
        assert w in flat, (w, flat)
    assert not (tmp_path / "out.png").exists()  # nothing half-written


def test_bench_sim_json_smoke() -> None:
    code, text = run("bench", "sim", "--steps", "200", "--reference-scans", "20", "--json")
    assert code == 0, text
    res = json.loads(text)
    for key in ("step_per_s", "scan_us", "naive_scan_us", "speedup_vs_naive", "numpy_scan_us"):
        assert set(res[key]) == {"senv2", "denv0"} and all(v > 0 for v in res[key].values())
    assert all(d < 1e-6 for d in res["max_abs_diff_vs_pymunk_m"].values())
    code, text = run("bench", "sim", "--world", "nowhere", "--steps", "100")
    assert code == 2 and "unknown world" in text


def _png_header(width: int, height: int) -> bytes:
    """A PNG whose IHDR declares width × height 8-bit grey pixels, with one tiny IDAT chunk
    (valid CRCs: PIL identifies it from the header and would decode only on load)."""
    import struct
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(bytes(64)))
        + chunk(b"IEND", b"")
    )


@pytest.mark.parametrize(
    ("image", "data"),
    [
        ("bomb.pgm", b"P5\n100000 100000\n255\n" + bytes(64)),  # 1e10 pixels: PIL's own bomb error
        ("bomb.png", _png_header(100_000, 100_000)),
        ("big.pgm", b"P5\n9000 9000\n255\n" + bytes(64)),  # 8.1e7: under PIL's limit, over ours
        ("big.png", _png_header(9000, 9000)),
    ],
)
def test_a_map_image_over_the_pixel_limit_is_refused_before_decoding(
    image: str, data: bytes, tmp_path: Path
) -> None:
    from prsa_cli.simulator.rosmap import MAX_MAP_PIXELS

    (tmp_path / image).write_bytes(data)
    yaml_path = tmp_path / "map.yaml"
    yaml_path.write_text(f"image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    out = tmp_path / "m.png"
    code, text = run("worlds", "show", str(yaml_path), "--out", str(out))
    assert code == 2, text
    assert "Traceback" not in text and "DecompressionBomb" not in text
    assert str(yaml_path) in text and "'image'" in text and f"{MAX_MAP_PIXELS:,}" in text
    assert not out.exists()  # nothing written
