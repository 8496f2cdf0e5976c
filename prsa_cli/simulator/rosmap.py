"""ROS ``map_server`` maps (YAML + PGM/PNG) as worlds.

The YAML keys follow map_server: ``image`` (relative to the YAML file), ``resolution``
[m/pixel], ``origin`` [x, y, yaw] of the lower-left pixel, ``negate``,
``occupied_thresh``, ``free_thresh`` and optionally ``mode`` (``trinary`` (default),
``scale`` or ``raw``). Pixel classification, as map_server does it:

* trinary / scale: p = (255 - v) / 255 (v / 255 when ``negate``), v the grey value
  (RGB channels averaged); p > occupied_thresh is occupied, p < free_thresh is free,
  anything else is unknown; in ``scale`` mode a transparent pixel is unknown too;
* raw: v is the occupancy in percent (0..100): v > 100 * occupied_thresh occupied,
  v < 100 * free_thresh free, otherwise (including v > 100) unknown.

Occupied cells, and unknown cells unless ``unknown_is_free``, are merged into few
axis-aligned boxes (greedy maximal rectangles). The world is walled on the map's
extent; starts and goals are drawn from its free space. A non-zero origin yaw is
rejected with a clear error (rotate the image instead).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from prsa_cli.errors import InputError, input_error
from prsa_cli.simulator.geometry import Box, StaticShape, WorldSpec

# [px] the largest map image read: 8000 × 8000 cells, 400 m × 400 m at 5 cm, far beyond any
# world the simulator steps through at speed; one limit for PGM and PNG, checked on the header
MAX_MAP_PIXELS = 64_000_000
ROS_MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")


class RosMapYaml(BaseModel):
    """The map_server YAML document."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    image: str = Field(min_length=1)
    resolution: float = Field(gt=0.0)
    origin: tuple[float, float, float]
    negate: int = Field(0, ge=0, le=1)
    occupied_thresh: float = Field(0.65, gt=0.0, le=1.0)
    free_thresh: float = Field(0.196, ge=0.0, lt=1.0)
    mode: Literal["trinary", "scale", "raw"] = "trinary"

    @field_validator("origin", mode="before")
    @classmethod
    def _origin_2d(cls, v: object) -> object:
        if isinstance(v, list | tuple) and len(v) == 2:
            return (*v, 0.0)
        return v

    @model_validator(mode="after")
    def _thresholds(self) -> RosMapYaml:
        if self.free_thresh >= self.occupied_thresh:
            raise ValueError(
                f"free_thresh ({self.free_thresh}) must be below occupied_thresh ({self.occupied_thresh})"
            )
        return self


@dataclass(frozen=True)
class RosMap:
    """A decoded map: per-cell classes with row 0 at the bottom (world y up)."""

    occupied: NDArray[np.bool_]
    free: NDArray[np.bool_]
    resolution: float  # [m / cell]
    origin: tuple[float, float, float]  # [m, m, rad]
    source: Path

    @property
    def unknown(self) -> NDArray[np.bool_]:
        return ~(self.occupied | self.free)


def _yaml_error(path: Path, exc: ValidationError) -> InputError:
    from prsa_cli.simulator.file_errors import pydantic_error

    return pydantic_error(
        path, exc, allowed={"": ROS_MAP_KEYS}, doc="see the map_server format in docs/simulator.md"
    )


def read_ros_map(path: str | Path) -> RosMap:
    """Read and classify a map_server map; raises :class:`InputError` for a bad file."""
    path = Path(path)
    meta = _read_yaml(path)
    arr, alpha = _read_image(path, meta)
    occupied, free = _classify(arr, alpha, meta)
    # image row 0 is the top of the map; grid row 0 is the bottom
    return RosMap(np.flipud(occupied).copy(), np.flipud(free).copy(), meta.resolution, meta.origin, path)


def _read_yaml(path: Path) -> RosMapYaml:
    """The map's YAML document, validated; a rotated origin is refused."""
    import yaml

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise input_error(path, None, "no such map file", "check the path to the map's YAML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise input_error(
            path, None, f"cannot read the file ({exc})", "pass a readable map_server YAML file"
        ) from None
    if not text.strip():
        raise input_error(
            path, None, "the map file is empty", f"write the map_server keys {', '.join(ROS_MAP_KEYS)}"
        )
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise input_error(path, None, f"invalid YAML ({exc})", "fix the YAML syntax") from None
    if not isinstance(doc, dict):
        raise input_error(
            path, None, "the map file must be a YAML mapping", f"use the keys {', '.join(ROS_MAP_KEYS)}"
        )
    try:
        meta = RosMapYaml.model_validate(doc)
    except ValidationError as exc:
        raise _yaml_error(path, exc) from None
    if meta.origin[2] != 0.0:
        raise input_error(
            path,
            "origin",
            f"a rotated map (yaw = {meta.origin[2]:g} rad) is not supported",
            "rotate the image instead and set the yaw to 0 (map_server users mostly ignore yaw too)",
        )
    return meta


def _read_image(path: Path, meta: RosMapYaml) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """The grey values (RGB averaged) and the alpha channel, if any, of the map's image."""
    from PIL import UnidentifiedImageError

    image_path = (path.parent / meta.image) if not Path(meta.image).is_absolute() else Path(meta.image)
    if not image_path.is_file():
        raise input_error(
            path,
            "image",
            f"the image '{meta.image}' does not exist (looked for {image_path})",
            "put the PGM/PNG next to the YAML file or fix the 'image' path",
        )
    try:
        with _open_image(path, meta.image, image_path) as img:
            img.load()
            arr, alpha = _pixels(img)
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise input_error(
            path, "image", f"cannot decode '{meta.image}' ({exc})", "use an 8-bit PGM or PNG"
        ) from None
    if arr.size == 0:
        raise input_error(path, "image", f"'{meta.image}' has no pixels", "use a non-empty image")
    return arr, alpha


def _classify(
    arr: NDArray[np.float64], alpha: NDArray[np.float64] | None, meta: RosMapYaml
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The occupied and the free pixels, by map_server's rules for ``meta.mode`` (module docstring)."""
    if meta.mode == "raw":
        occupied = arr > 100.0 * meta.occupied_thresh
        free = arr < 100.0 * meta.free_thresh
        occupied &= arr <= 100.0
        return occupied, free
    p = arr / 255.0 if meta.negate else (255.0 - arr) / 255.0
    occupied = p > meta.occupied_thresh
    free = p < meta.free_thresh
    if meta.mode == "scale" and alpha is not None:
        transparent = alpha < 255
        occupied &= ~transparent
        free &= ~transparent
    return occupied, free


def _open_image(path: Path, name: str, image_path: Path) -> Any:
    """The image, opened lazily (header only); refused before decoding if it has more than
    ``MAX_MAP_PIXELS`` pixels, whatever its format (PGM or PNG)."""
    import warnings

    from PIL import Image

    def too_large(size: str) -> InputError:
        return input_error(
            path,
            "image",
            f"'{name}' is {size}, more than the {MAX_MAP_PIXELS:,} pixels prsa reads (a larger header "
            "is most likely corrupt, or a decompression bomb)",
            "crop or downsample the map (e.g. a coarser resolution)",
        )

    try:
        with warnings.catch_warnings():  # PIL's own bomb warning, too, is a refusal here
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            img = Image.open(image_path)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise too_large("a decompression bomb by PIL's own limit") from None
    width, height = img.size
    if width * height > MAX_MAP_PIXELS:
        img.close()
        raise too_large(f"{width} × {height} pixels")
    return img


def _pixels(img: object) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    from PIL import Image

    assert isinstance(img, Image.Image)
    alpha = None
    if img.mode in ("I;16", "I;16B", "I;16L", "I"):
        arr = np.asarray(img, dtype=np.float64)
        arr = arr * (255.0 / 65535.0) if arr.max() > 255 else arr
        return arr, None
    if img.mode in ("RGBA", "LA", "PA") or (img.mode == "P" and "transparency" in img.info):
        rgba = np.asarray(img.convert("RGBA"), dtype=np.float64)
        alpha = rgba[..., 3]
        return rgba[..., :3].mean(axis=2), alpha
    if img.mode == "L":
        return np.asarray(img, dtype=np.float64), None
    rgb = np.asarray(img.convert("RGB"), dtype=np.float64)
    return rgb.mean(axis=2), None


def map_rectangles(mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Disjoint rectangles ``[r0, c0, r1, c1]`` (inclusive cells) covering ``mask``."""
    from prsa_cli.simulator._grid_kernels import merge_rectangles

    return np.asarray(merge_rectangles(np.ascontiguousarray(mask)))


def load_ros_map(path: str | Path, unknown_is_free: bool = False, name: str | None = None) -> WorldSpec:
    """A world whose obstacles are the map's occupied (and, by default, unknown) cells."""
    m = read_ros_map(path)
    blocked = m.occupied if unknown_is_free else ~m.free
    free = ~blocked
    if not free.any():
        what = "occupied" if unknown_is_free else "occupied or unknown"
        raise input_error(
            m.source,
            "image",
            f"the map has no free space (all {blocked.size} cells are {what})",
            "check 'negate', 'free_thresh' and 'occupied_thresh' against the image's grey values",
        )
    rects = map_rectangles(blocked)
    res = m.resolution
    ox, oy, _ = m.origin
    rows, cols = blocked.shape
    obstacles: list[StaticShape] = [
        Box(
            (ox + (c0 + c1 + 1) * 0.5 * res, oy + (r0 + r1 + 1) * 0.5 * res),
            ((c1 - c0 + 1) * res, (r1 - r0 + 1) * res),
        )
        for r0, c0, r1, c1 in rects.tolist()
    ]
    world = WorldSpec(
        name=name or m.source.parent.name or m.source.stem,
        bounds=(ox, oy, ox + cols * res, oy + rows * res),
        walls=True,
        obstacles=tuple(obstacles),
        source=str(m.source),
        description=f"ROS map {m.source.name}: {cols}x{rows} cells at {res:g} m, {len(rects)} merged boxes",
    )
    world._cache["rosmap"] = m
    return world
