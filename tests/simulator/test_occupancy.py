"""Occupancy grids: rasterisation, inflation, rectangles, components and paths vs brute-force references."""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from prsa_cli.simulator.geometry import Box, Circle, Polygon, Segment, WorldSpec
from prsa_cli.simulator.occupancy import OccupancyGrid, _dilate, rasterize
from prsa_cli.simulator.rosmap import map_rectangles


def test_axis_aligned_box_on_the_grid_marks_exactly_its_cells() -> None:
    world = WorldSpec("b", (0, 0, 4, 4), False, (Box((1.0, 2.0), (1.0, 0.6)),))  # x 0.5..1.5, y 1.7..2.3
    g = rasterize(world, 0.1)
    assert g.data.shape == (40, 40)
    assert g.data.sum() == 10 * 6
    assert g.data[17:23, 5:15].all()


@pytest.mark.parametrize(
    "shape",
    [
        Box((2.03, 1.97), (1.3, 0.7), 0.6),
        Circle((2.11, 2.04), 0.77),
        Segment((0.3, 0.41), (3.6, 2.93)),
        Polygon(((0.5, 0.5), (3.1, 1.0), (1.7, 3.4))),
    ],
)
def test_rasterisation_is_exact_at_the_cell_level(shape: object) -> None:
    """Occupied iff the shape meets the cell interior: checked by dense point sampling inside each cell."""
    world = WorldSpec("s", (0, 0, 4, 4), False, (shape,))  # type: ignore[arg-type]
    g = rasterize(world, 0.2)
    from prsa_cli.simulator.tasks import static_distance

    k = 24  # samples per cell side
    offs = (np.arange(k) + 0.5) / k * 0.2
    for r in range(g.rows):
        for c in range(g.cols):
            x0, y0 = c * 0.2, r * 0.2
            xs, ys = np.meshgrid(x0 + offs, y0 + offs)
            d = static_distance(world, np.column_stack([xs.ravel(), ys.ravel()]))
            # a sample within half a sample spacing of the shape: the cell certainly meets it
            certainly = (
                bool((d <= 0.0).any()) if not isinstance(shape, Segment) else bool((d < 0.2 / k / 2).any())
            )
            possibly = bool((d < 0.2 / k * 0.75).any())
            if certainly:
                assert g.data[r, c], (r, c)
            if not possibly:
                assert not g.data[r, c], (r, c)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    mask=arrays(np.bool_, st.tuples(st.integers(1, 25), st.integers(1, 25)), elements=st.booleans()),
    radius=st.floats(0.0, 4.5),
    border=st.booleans(),
)
def test_inflation_matches_brute_force(mask: np.ndarray, radius: float, border: bool) -> None:
    out = _dilate(mask, radius, border)
    rows, cols = mask.shape
    R = math.floor(radius + 1e-9)
    ref = np.zeros_like(mask)
    for r in range(rows):
        for c in range(cols):
            for dr in range(-R, R + 1):
                for dc in range(-R, R + 1):
                    if dr * dr + dc * dc > radius * radius + 1e-9:
                        continue
                    rr, cc = r + dr, c + dc
                    inside = 0 <= rr < rows and 0 <= cc < cols
                    if (inside and mask[rr, cc]) or (not inside and border):
                        ref[r, c] = True
    assert np.array_equal(out, ref)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(mask=arrays(np.bool_, st.tuples(st.integers(1, 40), st.integers(1, 40)), elements=st.booleans()))
def test_merged_rectangles_tile_the_mask_exactly(mask: np.ndarray) -> None:
    rects = map_rectangles(mask)
    cover = np.zeros(mask.shape, dtype=np.int32)
    for r0, c0, r1, c1 in rects:
        cover[r0 : r1 + 1, c0 : c1 + 1] += 1
    assert np.array_equal(cover, mask.astype(np.int32))  # disjoint and complete
    assert len(rects) <= mask.sum()


def _bfs_components(free: np.ndarray) -> int:
    rows, cols = free.shape
    seen = np.zeros_like(free)
    k = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if not free[r0, c0] or seen[r0, c0]:
                continue
            k += 1
            q = deque([(r0, c0)])
            seen[r0, c0] = True
            while q:
                r, c = q.popleft()
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        rr, cc = r + dr, c + dc
                        if (
                            (dr or dc)
                            and 0 <= rr < rows
                            and 0 <= cc < cols
                            and free[rr, cc]
                            and not seen[rr, cc]
                        ):
                            if dr and dc and not (free[r + dr, c] or free[r, c + dc]):
                                continue
                            seen[rr, cc] = True
                            q.append((rr, cc))
    return k


@settings(max_examples=40, deadline=None, derandomize=True)
@given(mask=arrays(np.bool_, st.tuples(st.integers(2, 20), st.integers(2, 20)), elements=st.booleans()))
def test_components_and_paths_match_a_python_reference(mask: np.ndarray) -> None:
    g = OccupancyGrid(mask, 1.0, (0.0, 0.0))
    labels = g.components()
    assert labels.max() == _bfs_components(~mask)
    assert np.array_equal(labels > 0, ~mask)
    free = np.argwhere(~mask)
    if len(free) >= 2:
        (r0, c0), (r1, c1) = free[0], free[-1]
        path = g.shortest_path((c0 + 0.5, r0 + 0.5), (c1 + 0.5, r1 + 0.5))
        connected = labels[r0, c0] == labels[r1, c1]
        assert (path is not None) == connected
        if path is not None:
            cells = [g.cell_of(x, y) for x, y in path]
            assert cells[0] == (r0, c0) and cells[-1] == (r1, c1)
            for (ra, ca), (rb, cb) in itertools.pairwise(cells):
                assert max(abs(ra - rb), abs(ca - cb)) == 1 and not mask[rb, cb]
