"""pymunk spaces built from a :class:`WorldSpec`.

The simulator's hot path never touches pymunk: it casts rays and measures distances
with flat arrays (see :mod:`prsa_cli.simulator.scene`). pymunk is the reference
world: the simulator exposes a synchronised :class:`pymunk.Space` for planners,
tests and users, and the dynamic-obstacle paths are swept with pymunk queries.

Shape categories let queries pick what they see:

* ``STATIC`` -- obstacles and walls, on ``space.static_body``;
* ``DYNAMIC`` -- the kinematic bodies of dynamic obstacles;
* ``ROBOT`` -- the robot's kinematic body with its footprint circle.

Use :data:`OBSTACLE_FILTER` to query obstacles only (what the LiDAR sees).
"""

from __future__ import annotations

from collections.abc import Iterable

import pymunk

from prsa_cli.simulator.geometry import Box, Circle, DynamicObstacle, Polygon, Segment, StaticShape, Vec2

STATIC = 0b001
DYNAMIC = 0b010
ROBOT = 0b100

OBSTACLE_FILTER = pymunk.ShapeFilter(mask=STATIC | DYNAMIC)
STATIC_FILTER = pymunk.ShapeFilter(mask=STATIC)
ALL_FILTER = pymunk.ShapeFilter()


def make_static_shape(body: pymunk.Body, shape: StaticShape) -> pymunk.Shape:
    """A pymunk shape for a static obstacle, in world coordinates on ``body``."""
    out: pymunk.Shape
    if isinstance(shape, Segment):
        out = pymunk.Segment(body, shape.a, shape.b, 0.0)
    elif isinstance(shape, Circle):
        out = pymunk.Circle(body, shape.radius, offset=shape.center)
    elif isinstance(shape, Box):
        out = pymunk.Poly(body, list(shape.vertices()), radius=0.0)
    elif isinstance(shape, Polygon):
        out = pymunk.Poly(body, list(shape.vertices), radius=0.0)
    else:  # pragma: no cover - exhaustive over StaticShape
        raise TypeError(f"unknown shape {shape!r}")
    out.filter = pymunk.ShapeFilter(categories=STATIC)
    return out


def make_local_shape(body: pymunk.Body, shape: Box | Circle) -> pymunk.Shape:
    """A pymunk shape for a moving obstacle, relative to its body (centre at the body origin)."""
    out: pymunk.Shape
    if isinstance(shape, Circle):
        out = pymunk.Circle(body, shape.radius)
    else:
        out = pymunk.Poly(body, list(Box((0.0, 0.0), shape.size, shape.angle).vertices()), radius=0.0)
    return out


def static_space(shapes: Iterable[StaticShape]) -> pymunk.Space:
    """A fresh space holding only static shapes (category ``STATIC``)."""
    space = pymunk.Space()
    space.add(*[make_static_shape(space.static_body, s) for s in shapes])
    return space


def add_dynamic_bodies(space: pymunk.Space, obstacles: Iterable[DynamicObstacle]) -> list[pymunk.Body]:
    """Add one kinematic body per dynamic obstacle, at its start position."""
    bodies = []
    for obs in obstacles:
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position = obs.shape.center
        shape = make_local_shape(body, obs.shape)
        shape.filter = pymunk.ShapeFilter(categories=DYNAMIC)
        space.add(body, shape)
        bodies.append(body)
    return bodies


def add_robot_body(space: pymunk.Space, radius: float, position: Vec2) -> pymunk.Body:
    """Add the robot's kinematic body and footprint circle (category ``ROBOT``)."""
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    body.position = position
    shape = pymunk.Circle(body, radius)
    shape.filter = pymunk.ShapeFilter(categories=ROBOT)
    space.add(body, shape)
    return body


def probe_shape(shape: Box | Circle, center: Vec2) -> pymunk.Shape:
    """A free-standing shape (own kinematic body at ``center``) for ``space.shape_query``."""
    body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    body.position = center
    return make_local_shape(body, shape)


def overlaps(
    space: pymunk.Space, shape: Box | Circle, center: Vec2, shape_filter: pymunk.ShapeFilter
) -> bool:
    """True when ``shape`` placed at ``center`` overlaps anything ``shape_filter`` selects."""
    probe = probe_shape(shape, center)
    # the probe must pass the other shapes' masks: give it every category
    probe.filter = pymunk.ShapeFilter(categories=pymunk.ShapeFilter.ALL_CATEGORIES(), mask=shape_filter.mask)
    hits = space.shape_query(probe)
    return any(h.contact_point_set is not None and len(h.contact_point_set.points) > 0 for h in hits)
