"""The clusters of one scan, as :mod:`.obstacle_tracking` cuts and measures them, in numpy.

A cluster is a run of neighbouring beams within ``reach`` whose ranges differ by less than
``cluster_gap``, at most ``max_extent`` wide (wider is a wall). Each gets its centroid, and
its circle and line fits, in the odometry frame. This is the reference of the compiled
tracker (:func:`~prsa_cli.safety._kernels.cluster_kernel`, ``circle_fit``, ``line_fit``):
the same float operations in the same order, so the two decide alike to the bit.

Units: metres, radians; scan index 0 = rightmost beam.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class ClusterSettings(Protocol):
    """What the clustering reads of :class:`~prsa_cli.safety.obstacle_tracking.TrackerConfig`
    (which fits; named here, not imported: that module imports this one)."""

    @property
    def reach(self) -> float: ...  # [m]
    @property
    def cluster_gap(self) -> float: ...  # [m]
    @property
    def max_extent(self) -> float: ...  # [m]
    @property
    def fit_radius(self) -> float: ...  # [m]
    @property
    def fit_residual(self) -> float: ...  # [m]
    @property
    def line_width(self) -> float: ...  # [m]


def scan_clusters(
    ranges: FloatArray,
    pose: tuple[float, float, float],
    cfg: ClusterSettings,
    cos: FloatArray,
    sin: FloatArray,
) -> tuple[list[tuple[int, int]], FloatArray, NDArray[np.bool_]]:
    """The trackable clusters, their centroids (odometry frame) and which are seen only in part
    (the numpy reference of :func:`~prsa_cli.safety._kernels.cluster_kernel`)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.stack([ranges * cos, ranges * sin], axis=1)
    # each point into the odometry frame, and summed, beam by beam in the compiled kernel's order:
    # the same float operations, so the two trackers' velocities agree to the bit and a speed
    # that lands on a threshold falls the same way in both
    world = np.array([(x + c * lx - s * ly, y + s * lx + c * ly) for lx, ly in local.tolist()]).reshape(-1, 2)
    clusters = cluster_spans(ranges, local, cfg)
    centroids = np.zeros((len(clusters), 2))
    for k, (a, b) in enumerate(clusters):
        sx = sy = 0.0
        for wx, wy in world[a:b].tolist():
            sx += wx
            sy += wy
        centroids[k] = sx / (b - a), sy / (b - a)
    return clusters, centroids, partial_views(ranges, clusters)


def shape_fits(
    ranges: FloatArray,
    pose: tuple[float, float, float],
    cfg: ClusterSettings,
    cos: FloatArray,
    sin: FloatArray,
    clusters: list[tuple[int, int]],
    centroids: FloatArray,
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray, NDArray[np.bool_]]:
    """Each cluster's circle centre (odometry frame) and whether its points lie on a circle, and
    its line's normal and whether they lie on a line: :func:`~prsa_cli.safety._kernels.circle_fit`
    and ``line_fit``, run as plain Python (their float operations, in order, so the compiled
    tracker and this reference decide alike; tests check both against shapes worked by hand)."""
    from prsa_cli.safety._kernels import circle_fit, cluster_moments, line_fit

    moments_of = getattr(cluster_moments, "py_func", cluster_moments)
    fit_circle = getattr(circle_fit, "py_func", circle_fit)
    fit_line = getattr(line_fit, "py_func", line_fit)
    at = np.array(pose, dtype=np.float64)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    m = len(clusters)
    fits, ok = np.zeros((m, 2)), np.zeros(m, dtype=np.bool_)
    normals, straight = np.zeros((m, 2)), np.zeros(m, dtype=np.bool_)
    for k, (a, b) in enumerate(clusters):
        cx, cy = float(centroids[k, 0]), float(centroids[k, 1])
        moments = moments_of(ranges, cos, sin, at, c, s, a, b, cx, cy)
        fx, fy, valid = fit_circle(
            ranges, cos, sin, at, c, s, a, b, cx, cy, moments, cfg.fit_radius, cfg.fit_residual
        )
        fits[k], ok[k] = (fx, fy), valid
        nx, ny, line = fit_line(moments, b - a, cfg.line_width)
        normals[k], straight[k] = (nx, ny), line
    return fits, ok, normals, straight


def partial_views(ranges: FloatArray, clusters: list[tuple[int, int]]) -> NDArray[np.bool_]:
    """Clusters seen only in part: cut by the edge of the field of view, or by something nearer
    beside them (an occluder)."""
    n = len(ranges)
    if not clusters:
        return np.zeros(0, dtype=np.bool_)
    a = np.array([c[0] for c in clusters])
    b = np.array([c[1] for c in clusters])
    cut_left = (a == 0) | (ranges[np.maximum(a - 1, 0)] < ranges[a])
    cut_right = (b == n) | (ranges[np.minimum(b, n - 1)] < ranges[b - 1])
    return np.asarray(cut_left | cut_right)


def cluster_spans(ranges: FloatArray, local: FloatArray, cfg: ClusterSettings) -> list[tuple[int, int]]:
    """[start, end) beam index ranges of the trackable clusters (within reach, not walls)."""
    near = ranges < cfg.reach
    n = len(ranges)
    # a cluster starts where a beam within reach follows one out of reach, or a range jump
    jump = np.abs(np.diff(ranges)) > cfg.cluster_gap
    starts = np.flatnonzero(near & np.concatenate([[True], jump | ~near[:-1]]))
    ends = np.flatnonzero(near & np.concatenate([jump | ~near[1:], [True]])) + 1
    width = np.hypot(*(local[ends - 1] - local[starts]).T) if len(starts) else np.zeros(0)
    keep = width <= cfg.max_extent
    assert len(starts) == len(ends) <= n
    return [(int(a), int(b)) for a, b in zip(starts[keep], ends[keep], strict=True)]
