"""Costmaps: exact distance transform, inflation values worked by hand, obstacle layer, windows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from prsa_cli.planners.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    GridGeometry,
    ObstacleLayer,
    distance_transform,
    inflation_cost,
    local_costmap,
    make_costmap,
    pad_grid,
)


def brute_force_distance(occupied: np.ndarray[tuple[int, int], np.dtype[np.bool_]]) -> np.ndarray:
    cells = np.argwhere(occupied)
    rows, cols = np.indices(occupied.shape)
    if len(cells) == 0:
        return np.full(occupied.shape, np.inf)
    d = np.hypot(rows[..., None] - cells[:, 0], cols[..., None] - cells[:, 1])
    nearest: np.ndarray = d.min(axis=-1)
    return nearest


@pytest.mark.parametrize("seed", range(20))
def test_distance_transform_is_exact(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(1, 30, size=2))
    occupied = rng.random(shape) < rng.uniform(0.005, 0.3)
    np.testing.assert_allclose(distance_transform(occupied), brute_force_distance(occupied), atol=1e-9)


def test_distance_transform_of_an_empty_grid_is_infinite():
    assert np.isinf(distance_transform(np.zeros((4, 5), dtype=bool))).all()


def test_inflation_values_by_hand():
    # inscribed 0.35 m, inflation radius 0.8 m, cost_scaling_factor 5 /m.
    d = np.array([0.0, 0.05, 0.35, 0.40, 0.50, 0.80, 0.85])
    cost = inflation_cost(d, 0.35, 0.8, 5.0)
    # 252 e^{-5 (0.40-0.35)} = 252 e^{-0.25} = 196.26 -> 196 ;
    # 252 e^{-0.75} = 119.04 -> 119 ; 252 e^{-2.25} = 26.56 -> 26 ; past the radius: 0.
    assert cost.tolist() == [254, 253, 253, 196, 119, 26, 0]
    assert cost.dtype == np.uint8


def test_costmap_around_one_obstacle_cell_by_hand():
    geo = GridGeometry(resolution=0.05, origin=(0.0, 0.0), shape=(41, 41))
    occupied = np.zeros(geo.shape, dtype=bool)
    occupied[20, 20] = True
    cm = make_costmap(occupied, geo, inscribed_radius=0.35, inflation_radius=0.8, cost_scaling_factor=5.0)
    assert cm.cost[20, 20] == LETHAL_OBSTACLE
    assert cm.cost[20, 27] == INSCRIBED_INFLATED_OBSTACLE  # 7 cells = 0.35 m
    assert cm.cost[20, 28] == 196  # 8 cells = 0.40 m
    assert cm.cost[26, 26] == math.floor(252 * math.exp(-5.0 * (math.hypot(6, 6) * 0.05 - 0.35)))
    assert cm.cost[20, 36] == 26  # 16 cells = 0.80 m: on the inflation radius
    assert cm.cost[20, 37] == 0
    assert cm.distance[23, 24] == pytest.approx(0.25)  # (3, 4) cells -> 5 cells
    assert cm.cost_at(1.02, 1.02) == LETHAL_OBSTACLE  # world point inside cell (20, 20)
    assert cm.cost_at(-1.0, 0.5) == LETHAL_OBSTACLE  # off the grid


def test_geometry_cells_and_centres():
    geo = GridGeometry(resolution=0.1, origin=(-1.0, 2.0), shape=(10, 20))
    assert geo.cell_of(-0.95, 2.05) == (0, 0)
    assert geo.cell_of(0.05, 2.55) == (5, 10)
    assert geo.center_of(5, 10) == pytest.approx((0.05, 2.55))
    assert not geo.contains(*geo.cell_of(-1.01, 2.5))


def test_pad_grid_keeps_world_positions():
    geo = GridGeometry(resolution=0.05, origin=(0.0, 0.0), shape=(4, 6))
    occ = np.zeros(geo.shape, dtype=bool)
    occ[1, 2] = True
    grown, g2 = pad_grid(occ, geo, 0.1)
    assert grown.shape == (8, 10) and g2.origin == pytest.approx((-0.1, -0.1))
    x, y = geo.center_of(1, 2)
    assert grown[g2.cell_of(x, y)]
    assert grown.sum() == 1


def _layer() -> ObstacleLayer:
    return ObstacleLayer(GridGeometry(0.05, (-5.0, -5.0), (200, 200)), obstacle_range=2.5, raytrace_range=3.0)


def test_obstacle_layer_marks_returns_and_clears_beams():
    layer = _layer()
    angles = np.array([0.0, math.pi / 2])
    layer.update((0.0, 0.0, 0.0), np.array([2.02, 8.0]), angles, range_max=8.0)
    g = layer.geometry
    assert layer.marks[g.cell_of(2.02, 0.0)]  # a return ahead is marked
    assert layer.marks.sum() == 1  # the max-range beam marks nothing
    # the obstacle moves away: the next beam passes through the old cell and clears it
    layer.update((0.0, 0.0, 0.0), np.array([3.0, 8.0]), angles, range_max=8.0)
    assert not layer.marks[g.cell_of(2.02, 0.0)]
    assert layer.marks.sum() == 0  # 3.0 m is past obstacle_range (2.5 m): not marked


def test_obstacle_layer_max_range_beam_clears_within_raytrace_range():
    layer = _layer()
    layer.marks[layer.geometry.cell_of(0.0, 1.5)] = True
    layer.marks[layer.geometry.cell_of(0.0, 3.5)] = True
    layer.update((0.0, 0.0, 0.0), np.array([8.0]), np.array([math.pi / 2]), range_max=8.0)
    assert not layer.marks[layer.geometry.cell_of(0.0, 1.5)]
    assert layer.marks[layer.geometry.cell_of(0.0, 3.5)]  # beyond raytrace_range: kept


def test_clear_outside_keeps_only_the_square_around_the_robot():
    layer = _layer()
    near, far = layer.geometry.cell_of(0.5, 0.5), layer.geometry.cell_of(2.5, 0.0)
    layer.marks[near] = layer.marks[far] = True
    layer.clear_outside((0.0, 0.0), side=3.0)
    assert layer.marks[near] and not layer.marks[far]


def test_local_costmap_window_sees_obstacles_just_outside_it():
    geo = GridGeometry(0.05, (0.0, 0.0), (200, 200))
    marks = np.zeros(geo.shape, dtype=bool)
    marks[geo.cell_of(5.0 + 2.2, 5.0)] = True  # 0.2 m outside a 4 m window centred at (5, 5)
    cm = local_costmap(marks, geo, (5.0, 5.0), 4.0, 0.35, 0.8, 5.0)
    assert cm.geometry.shape == (80, 80)
    assert cm.cost.max() < LETHAL_OBSTACLE  # the mark itself is outside
    row, col = cm.geometry.cell_of(5.0 + 1.95, 5.0)
    assert cm.cost[row, col] == INSCRIBED_INFLATED_OBSTACLE  # 0.25 m from the mark
    full = make_costmap(marks, geo, 0.35, 0.8, 5.0)
    r0, c0 = geo.cell_of(*cm.geometry.center_of(0, 0))
    np.testing.assert_array_equal(cm.cost, full.cost[r0 : r0 + 80, c0 : c0 + 80])
