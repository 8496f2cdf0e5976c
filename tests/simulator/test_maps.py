"""ROS map_server maps: loading, rectangle merging, and a scripted robot driving in each shared map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from prsa_cli.simulator.catalog import load_world
from prsa_cli.simulator.geometry import Box
from prsa_cli.simulator.physics import STATIC_FILTER
from prsa_cli.simulator.rosmap import load_ros_map, read_ros_map
from prsa_cli.simulator.simulator import D_COLL, Simulator
from prsa_cli.simulator.tasks import PATH_CLEARANCE, evaluation_tasks, reachability
from tests.simulator.conftest import follow_path
from tests.simulator.test_simulator import footprint_penetration


def test_every_shared_map_loads_into_few_boxes_that_reproduce_the_grid(shared_maps: list[Path]) -> None:
    for path in shared_maps:
        world = load_world(path)
        m = read_ros_map(path)
        blocked = ~m.free  # unknown counts as an obstacle by default
        assert blocked.any() and m.free.any()
        # merged boxes are few: far fewer than the blocked cells (a 600 x 600 map has < 300)
        assert len(world.obstacles) < max(300, blocked.sum() / 100), (path, len(world.obstacles))
        # rasterising the boxes at the map's resolution gives back exactly the blocked cells
        grid = reachability(world).grid
        assert grid.resolution == m.resolution and grid.data.shape == blocked.shape
        assert np.array_equal(grid.data, blocked)
        free_world = load_ros_map(path, unknown_is_free=True)  # only occupied cells are obstacles
        assert np.array_equal(reachability(free_world).grid.data, m.occupied)


def test_every_shared_map_can_be_driven_without_passing_through_walls(shared_maps: list[Path]) -> None:
    for path in shared_maps:
        world = load_world(path)
        grid = reachability(world).grid.inflate(PATH_CLEARANCE)
        reached = tried = 0
        for task in evaluation_tasks(world, 10, seed=1):
            route = grid.shortest_path(task.start[:2], task.goal)
            if route is None:
                continue
            tried += 1
            sim = Simulator(world)
            sim.reset(task.start, np.random.default_rng(0))

            def check(s: Simulator) -> None:
                space = s.space
                assert (
                    footprint_penetration(space, s.pose.x, s.pose.y, s.robot.radius, STATIC_FILTER.mask)
                    < 1e-6
                )
                near = space.point_query_nearest(s.pose[:2], 1e9, STATIC_FILTER)
                assert near is not None
                assert abs(near.distance - s.nearest_distance) < 1e-6
                assert s.collided == (near.distance <= D_COLL)

            reached += follow_path(sim, [*route, task.goal], check=check, max_steps=2500)
            if tried == 2:
                break
        assert tried == 2 and reached >= 1, path


def _write_map(tmp: Path, pixels: np.ndarray, **meta: object) -> Path:
    Image.fromarray(pixels.astype(np.uint8), mode="L").save(tmp / "m.pgm")
    doc = {
        "image": "m.pgm",
        "resolution": 0.1,
        "origin": [-1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **meta,
    }
    import yaml

    (tmp / "m.yaml").write_text(yaml.safe_dump(doc))
    return tmp / "m.yaml"


def test_pixel_classification_and_orientation(tmp_path: Path) -> None:
    img = np.full((20, 30), 254, dtype=np.uint8)  # free
    img[0, :] = 0  # top row occupied -> the top of the map (largest y)
    img[5:8, 10:12] = 205  # unknown
    path = _write_map(tmp_path, img)
    m = read_ros_map(path)
    assert m.occupied[-1].all() and m.occupied.sum() == 30  # flipped: image row 0 = grid top
    assert m.unknown.sum() == 6
    world = load_world(path)
    assert world.bounds == pytest.approx((-1.0, -2.0, 2.0, 0.0))
    boxes = [b for b in world.obstacles if isinstance(b, Box)]
    assert len(boxes) == len(world.obstacles)
    assert sum(b.size[0] * b.size[1] for b in boxes) == pytest.approx(36 * 0.01)
    neg = read_ros_map(_write_map(tmp_path, 255 - img, negate=1))
    assert np.array_equal(neg.occupied, m.occupied) and np.array_equal(neg.free, m.free)
    raw = np.full((4, 4), 0, dtype=np.uint8)
    raw[0, 0] = 100
    raw[1, 1] = 255
    r = read_ros_map(_write_map(tmp_path, raw, mode="raw"))
    assert r.occupied.sum() == 1 and r.free.sum() == 14
