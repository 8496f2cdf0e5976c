"""World files (TOML): schema, validation and loading. The format is documented in docs/simulator.md.

Validation happens in two layers, and either ends in one :class:`InputError` that
names the file, the field path (``obstacles[2].center[0]``), the problem and the fix:

1. the pydantic schema: types, required fields, unknown fields, finite numbers
   (TOML's ``nan``/``inf`` are rejected), positive sizes, known obstacle types;
2. geometry: convex polygons, regions and dynamic paths inside the bounds, dynamic
   obstacles that do not start inside static ones, fixed tasks whose start and goal
   are in free space and connected.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from prsa_cli.errors import InputError, input_error
from prsa_cli.simulator.file_errors import pydantic_error
from prsa_cli.simulator.geometry import (
    Box,
    Circle,
    DynamicObstacle,
    Polygon,
    Pose,
    Region,
    Segment,
    StaticShape,
    Task,
    WorldSpec,
    wrap_angle,
)

Point = tuple[float, float]
Positive = Annotated[float, Field(gt=0.0)]
Rect = tuple[float, float, float, float]

OBSTACLE_TYPES = ("segment", "box", "polygon", "circle")
DYNAMIC_TYPES = ("box", "circle")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SegmentModel(_Strict):
    type: Literal["segment"]
    a: Point
    b: Point


class BoxModel(_Strict):
    type: Literal["box"]
    center: Point
    size: tuple[Positive, Positive]
    angle_deg: float = 0.0


class PolygonModel(_Strict):
    type: Literal["polygon"]
    vertices: list[Point] = Field(min_length=3)


class CircleModel(_Strict):
    type: Literal["circle"]
    center: Point
    radius: Positive


ObstacleModel = Annotated[SegmentModel | BoxModel | PolygonModel | CircleModel, Field(discriminator="type")]


class _Motion(_Strict):
    speed: float = Field(ge=0.0)
    direction: Point | None = None
    direction_deg: float | None = None
    waypoints: list[Point] | None = Field(None, min_length=1)

    @model_validator(mode="after")
    def _one_motion(self) -> _Motion:
        given = [k for k in ("direction", "direction_deg", "waypoints") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of 'direction', 'direction_deg' and 'waypoints'"
                + (f" (got {', '.join(given)})" if given else "")
            )
        return self


class DynamicBoxModel(_Motion):
    type: Literal["box"]
    center: Point
    size: tuple[Positive, Positive]
    angle_deg: float = 0.0


class DynamicCircleModel(_Motion):
    type: Literal["circle"]
    center: Point
    radius: Positive


DynamicModel = Annotated[DynamicBoxModel | DynamicCircleModel, Field(discriminator="type")]


class TaskModel(_Strict):
    start: Point
    heading_deg: float = 0.0
    goal: Point


class WorldFile(_Strict):
    """Top level of a world file."""

    name: str | None = None
    description: str = ""
    bounds: Rect | None = None
    size: tuple[Positive, Positive] | None = None
    walls: bool = True
    map: str | None = None
    unknown_is_free: bool = False
    spawn_regions: list[Rect] = Field(default_factory=list)
    goal_regions: list[Rect] = Field(default_factory=list)
    obstacles: list[ObstacleModel] = Field(default_factory=list)
    dynamic: list[DynamicModel] = Field(default_factory=list)
    tasks: list[TaskModel] = Field(default_factory=list)

    @model_validator(mode="after")
    def _extent(self) -> WorldFile:
        if self.bounds is not None and self.size is not None:
            raise ValueError("give 'bounds' or 'size', not both")
        if self.bounds is None and self.size is None and self.map is None:
            raise ValueError(
                "the world needs an extent: give 'bounds' = [xmin, ymin, xmax, ymax] or 'size' = [w, h]"
            )
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            if not (x0 < x1 and y0 < y1):
                raise ValueError(f"'bounds' needs xmin < xmax and ymin < ymax, got {list(self.bounds)}")
        return self


_FIELDS: dict[str, tuple[str, ...]] = {
    "": tuple(WorldFile.model_fields),
    "segment": tuple(SegmentModel.model_fields),
    "box": tuple(BoxModel.model_fields),
    "polygon": tuple(PolygonModel.model_fields),
    "circle": tuple(CircleModel.model_fields),
    "dynamic box": tuple(DynamicBoxModel.model_fields),
    "dynamic circle": tuple(DynamicCircleModel.model_fields),
    "tasks": tuple(TaskModel.model_fields),
}


def validation_error(source: str | Path, exc: ValidationError) -> InputError:
    """One readable :class:`InputError` for a pydantic ``ValidationError`` on world file ``source``."""
    return pydantic_error(
        source,
        exc,
        allowed=_FIELDS,
        doc="see the world file format in docs/simulator.md",
        obstacle_types=OBSTACLE_TYPES,
        dynamic_types=DYNAMIC_TYPES,
    )


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; every failure is an :class:`InputError` naming the file."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise input_error(path, None, "no such world file", "check the path") from None
    except OSError as exc:
        raise input_error(
            path, None, f"cannot read the file ({exc})", "pass a readable TOML world file"
        ) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise input_error(
            path, None, "the file is not UTF-8 text", "save the world file as UTF-8 TOML"
        ) from None
    if not text.strip() or all(not ln.strip() or ln.lstrip().startswith("#") for ln in text.splitlines()):
        raise input_error(
            path,
            None,
            "the world file is empty",
            "describe the world: at least bounds = [xmin, ymin, xmax, ymax] (see docs/simulator.md)",
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise input_error(path, None, f"invalid TOML ({exc})", "fix the TOML syntax at that line") from None


def load_world_file(path: str | Path) -> WorldSpec:
    """Load and fully validate a TOML world file."""
    path = Path(path)
    doc = read_toml(path)
    try:
        spec = WorldFile.model_validate(doc)
    except ValidationError as exc:
        raise validation_error(path, exc) from None
    return build_world(spec, path)


def _shape(
    source: Path, field: str, model: SegmentModel | BoxModel | PolygonModel | CircleModel
) -> StaticShape:
    try:
        if isinstance(model, SegmentModel):
            return Segment(model.a, model.b)
        if isinstance(model, BoxModel):
            return Box(model.center, model.size, math.radians(model.angle_deg))
        if isinstance(model, PolygonModel):
            return Polygon(tuple(model.vertices))
        return Circle(model.center, model.radius)
    except ValueError as exc:
        raise input_error(source, field, str(exc), "fix the obstacle's geometry") from None


def _region(source: Path, field: str, rect: Rect, bounds: Rect) -> Region:
    try:
        region = Region(*rect)
    except ValueError as exc:
        raise input_error(source, field, str(exc), "write [xmin, ymin, xmax, ymax]") from None
    x0, y0, x1, y1 = bounds
    if region.xmin < x0 or region.ymin < y0 or region.xmax > x1 or region.ymax > y1:
        raise input_error(
            source,
            field,
            f"the region {list(rect)} extends outside the world bounds {list(bounds)}",
            "shrink the region to lie within 'bounds'",
        )
    return region


def build_world(spec: WorldFile, path: Path) -> WorldSpec:
    """Turn a schema-valid world file into a :class:`WorldSpec`, checking its geometry."""
    base = _base_map(spec, path)
    bounds = _bounds(spec, base)
    obstacles: list[StaticShape] = list(base.obstacles) if base is not None else []
    obstacles += [_shape(path, f"obstacles[{i}]", m) for i, m in enumerate(spec.obstacles)]
    dynamic = tuple(_dynamic(path, f"dynamic[{i}]", d) for i, d in enumerate(spec.dynamic))
    spawn = tuple(_region(path, f"spawn_regions[{i}]", r, bounds) for i, r in enumerate(spec.spawn_regions))
    goal = tuple(_region(path, f"goal_regions[{i}]", r, bounds) for i, r in enumerate(spec.goal_regions))
    tasks = tuple(
        Task(Pose(t.start[0], t.start[1], wrap_angle(math.radians(t.heading_deg))), t.goal)
        for t in spec.tasks
    )
    world = WorldSpec(
        name=spec.name or path.stem,
        bounds=bounds,
        walls=spec.walls,
        obstacles=tuple(obstacles),
        dynamic=dynamic,
        spawn_regions=spawn,
        goal_regions=goal,
        source=str(path),
        tasks=tasks,
        description=spec.description or (base.description if base is not None else ""),
    )
    _check_paths(world, path)
    if tasks:
        from prsa_cli.simulator.tasks import check_fixed_tasks

        check_fixed_tasks(world)
    return world


def _base_map(spec: WorldFile, path: Path) -> WorldSpec | None:
    """The ROS map the world file builds on (``map``, relative to the file), or ``None``."""
    if spec.map is None:
        return None
    from prsa_cli.simulator.rosmap import load_ros_map

    map_path = Path(spec.map) if Path(spec.map).is_absolute() else path.parent / spec.map
    if not map_path.is_file():
        raise input_error(
            path,
            "map",
            f"the map '{spec.map}' does not exist (looked for {map_path})",
            "fix the path; it is relative to the world file",
        )
    return load_ros_map(map_path, unknown_is_free=spec.unknown_is_free)


def _bounds(spec: WorldFile, base: WorldSpec | None) -> Rect:
    """``bounds`` as written, else ``size`` centred on the origin, else the map's bounds [m]."""
    if spec.bounds is not None:
        return spec.bounds
    if spec.size is not None:
        w, h = spec.size
        return (-0.5 * w, -0.5 * h, 0.5 * w, 0.5 * h)
    assert base is not None  # WorldFile._extent: no bounds and no size means a map
    return base.bounds


def _dynamic(source: Path, field: str, model: DynamicBoxModel | DynamicCircleModel) -> DynamicObstacle:
    """One moving obstacle; its direction from ``direction``, ``direction_deg`` or its waypoints."""
    shape: Box | Circle
    try:
        if isinstance(model, DynamicBoxModel):
            shape = Box(model.center, model.size, math.radians(model.angle_deg))
        else:
            shape = Circle(model.center, model.radius)
        direction = model.direction
        if model.direction_deg is not None:
            a = math.radians(model.direction_deg)
            direction = (math.cos(a), math.sin(a))
        waypoints = tuple(model.waypoints) if model.waypoints is not None else None
        return DynamicObstacle(shape, model.speed, direction, waypoints)
    except ValueError as exc:
        raise input_error(source, field, str(exc), "fix the dynamic obstacle") from None


def _check_paths(world: WorldSpec, source: Path) -> None:
    """Refuse a moving obstacle whose path leaves the free space, naming its field."""
    from prsa_cli.simulator.dynamics import PathError, compute_paths

    try:
        compute_paths(world)
    except PathError as exc:
        raise input_error(
            source,
            f"dynamic[{exc.index}].{exc.field}",
            str(exc),
            "move the obstacle or its waypoints into free space inside the bounds",
        ) from None
