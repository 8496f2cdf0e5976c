"""numba kernels on occupancy grids: connected components, shortest paths, rectangle merging."""

from __future__ import annotations

import heapq
import math

import numpy as np

from prsa_cli.simulator._kernels import _jit

# 8-neighbourhood: (drow, dcol)
_DR = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DC = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


@_jit
def _can_move(occ: np.ndarray, r: int, c: int, dr: int, dc: int) -> bool:
    rows, cols = occ.shape
    r2 = r + dr
    c2 = c + dc
    if r2 < 0 or r2 >= rows or c2 < 0 or c2 >= cols or occ[r2, c2]:
        return False
    # diagonal: no corner cutting between two occupied cells
    return not (dr != 0 and dc != 0 and occ[r + dr, c] and occ[r, c + dc])


@_jit
def label_components(occ: np.ndarray, labels: np.ndarray) -> int:
    """Label 8-connected free regions 1..K in ``labels`` (0 stays occupied); returns K."""
    rows, cols = occ.shape
    queue = np.empty(rows * cols, dtype=np.int64)
    k = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if occ[r0, c0] or labels[r0, c0] != 0:
                continue
            k += 1
            labels[r0, c0] = k
            head = 0
            tail = 0
            queue[tail] = r0 * cols + c0
            tail += 1
            while head < tail:
                cell = queue[head]
                head += 1
                r = cell // cols
                c = cell % cols
                for m in range(8):
                    dr = _DR[m]
                    dc = _DC[m]
                    if not _can_move(occ, r, c, dr, dc):
                        continue
                    r2 = r + dr
                    c2 = c + dc
                    if labels[r2, c2] == 0:
                        labels[r2, c2] = k
                        queue[tail] = r2 * cols + c2
                        tail += 1
    return k


@_jit
def dijkstra(occ: np.ndarray, r0: int, c0: int, r1: int, c1: int) -> np.ndarray:
    """Shortest 8-connected path (cells, (L, 2) int64) from (r0, c0) to (r1, c1); empty if none."""
    rows, cols = occ.shape
    dist = np.full(rows * cols, np.inf)
    prev = np.full(rows * cols, -1, dtype=np.int64)
    start = r0 * cols + c0
    goal = r1 * cols + c1
    dist[start] = 0.0
    heap = [(0.0, start)]
    while len(heap) > 0:
        d, cell = heapq.heappop(heap)
        if d > dist[cell]:
            continue
        if cell == goal:
            break
        r = cell // cols
        c = cell % cols
        for m in range(8):
            dr = _DR[m]
            dc = _DC[m]
            if not _can_move(occ, r, c, dr, dc):
                continue
            step = math.sqrt(2.0) if (dr != 0 and dc != 0) else 1.0
            nxt = (r + dr) * cols + (c + dc)
            nd = d + step
            if nd < dist[nxt]:
                dist[nxt] = nd
                prev[nxt] = cell
                heapq.heappush(heap, (nd, nxt))
    if dist[goal] == np.inf:
        return np.zeros((0, 2), dtype=np.int64)
    n = 1
    cell = goal
    while cell != start:
        cell = prev[cell]
        n += 1
    out = np.empty((n, 2), dtype=np.int64)
    cell = goal
    for i in range(n - 1, -1, -1):
        out[i, 0] = cell // cols
        out[i, 1] = cell % cols
        if i > 0:
            cell = prev[cell]
    return out


@_jit
def merge_rectangles(mask: np.ndarray) -> np.ndarray:
    """Cover the True cells of ``mask`` with disjoint axis-aligned rectangles, greedily.

    Scanning cells in row-major order, each uncovered True cell starts a rectangle that
    grows right as far as it can, then down (increasing row) while the whole span is
    True and uncovered. Returns rows ``[r0, c0, r1, c1]`` (inclusive), int64.
    """
    rows, cols = mask.shape
    used = np.zeros((rows, cols), dtype=np.bool_)
    out = np.empty((rows * cols, 4), dtype=np.int64)
    n = 0
    for r in range(rows):
        c = 0
        while c < cols:
            if not mask[r, c] or used[r, c]:
                c += 1
                continue
            c_end = c
            while c_end + 1 < cols and mask[r, c_end + 1] and not used[r, c_end + 1]:
                c_end += 1
            r_end = r
            while r_end + 1 < rows:
                ok = True
                for cc in range(c, c_end + 1):
                    if not mask[r_end + 1, cc] or used[r_end + 1, cc]:
                        ok = False
                        break
                if not ok:
                    break
                r_end += 1
            for rr in range(r, r_end + 1):
                for cc in range(c, c_end + 1):
                    used[rr, cc] = True
            out[n, 0] = r
            out[n, 1] = c
            out[n, 2] = r_end
            out[n, 3] = c_end
            n += 1
            c = c_end + 1
    return out[:n].copy()
