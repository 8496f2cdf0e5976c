"""Moving obstacles from the scan alone: clusters of scan points tracked from one scan to the next.

The shield (:mod:`.shield`) needs to know which scan points are about to move, and how
fast. Each scan is cut into clusters: runs of neighbouring beams whose ranges differ by
less than ``cluster_gap``. A cluster wider than ``max_extent`` is structure (a wall) and is
never tracked. Every other cluster's centroid is put into the odometry frame with the
robot's pose, and matched to the nearest centroid of the previous scan if that means a
speed of at most ``max_speed``. Its velocity is its displacement over the time between the
scans, smoothed with the previous estimate. The displacement of a cluster that lies on a
circle in both views is its circle's centre's. Any other is found by matching its points to
the previous view's outline (point-to-line ICP, :func:`~prsa_cli.safety._kernels.scan_match`):
the centroid of what is visible moves as the view changes (a box's corner as the robot
passes it, an object cut by the edge of the field as it comes in), the outline does not. A
cluster seen only in part (cut by the edge of the field of view, or by something nearer
beside it) is measured the same way, on the part both views share; where that fails, it
keeps the velocity its track had (an object coming from the side is cut by the field's
edge just before it arrives). A cluster whose speed is at least ``min_speed`` and whose
velocity has a component towards the robot of at least ``min_closing_speed`` (0: it is not
moving away) is **closing in**; its points are
handed to the shield with that velocity, to be extrapolated at it. A moving cluster that
leaves the field of view is remembered, and extrapolated, for ``memory`` seconds. A closing
cluster cut by the edge of the field is continued beyond the edge by phantom points over
``edge_extent`` metres of arc, at the edge beam's range: the part of an object outside the
field is what reaches a robot standing beside its path. The ghost of such a cluster keeps
its phantoms.

Assumptions (docs/safety.md): obstacles keep their velocity over the shield's horizon;
the pose comes from odometry and is exact between two scans (a drift of d metres per
step reads as a speed of d / dt); only what the LiDAR has seen is tracked, so an
obstacle that came from behind the robot (outside the 190° field) is unknown. A straight
piece is seen to move only across itself (the aperture problem), so its motion along
itself is the track's prediction.

Units: metres, seconds, radians; scan index 0 = rightmost beam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from prsa_cli.safety.scan_clusters import scan_clusters, shape_fits

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TrackerConfig:
    reach: float = 4.0  # [m] farther points are not tracked (they cannot matter within the horizon)
    cluster_gap: float = 0.2  # [m] a range jump between neighbouring beams larger than this splits clusters
    max_extent: float = 1.2  # [m] wider clusters are walls: never extrapolated
    max_speed: float = (
        1.0  # [m/s] a centroid that seems faster jumped (the cluster split or merged): a new track
    )
    min_speed: float = 0.15  # [m/s] slower clusters are read as static (centroid noise: the visible
    # part of a box changes as the robot passes it; at 0.1 one read at 0.11 m/s stopped a robot that
    # an obstacle then hit from behind, docs/safety.md)
    min_closing_speed: float = 0.0  # [m/s] clusters moving away faster than this are not extrapolated
    # (0.1 missed obstacles passing at an angle, which still clip the robot: docs/safety.md)
    smoothing: float = 0.5  # weight of the newest velocity measurement (exponential average)
    memory: float = 4.0  # [s] a moving object that left the field of view is extrapolated this long
    edge_extent: float = 0.6  # [m] a closing cluster cut by the field's edge is continued beyond the
    # edge by phantom points over this arc length (denv0's widest moving obstacle); 0: no phantoms
    edge_spacing: float = 0.05  # [m] between phantom points along that arc
    fit_residual: float = 0.02  # [m] a cluster whose points lie this close (RMS) to a circle is
    # measured by the circle's centre, not its centroid (the centroid of the visible arc moves as
    # the robot passes; 0: centroids only; docs/safety.md)
    fit_radius: float = 0.6  # [m] larger circles are no object's outline (half of max_extent)
    line_width: float = 0.02  # [m] a cluster whose points lie this close (RMS) to a line is measured
    # across the line only: a straight piece moving along itself looks the same, and pieces of a
    # wall seen at a grazing angle slide along it as the robot moves (0: off; docs/safety.md)
    match_residual: float = 0.08  # [m] a matched cluster that is no circle seen whole is measured by
    # matching its points to the last view's outline (point-to-line ICP), leaving out points
    # farther than this from it (newly seen parts); cut-off views too, so an object coming in at
    # the field's edge is measured (0: centroids, and cut-off views unmeasured; docs/safety.md)


@dataclass(frozen=True)
class MovingPoints:
    """Scan points closing in, in the robot frame at the time of the scan."""

    points: FloatArray  # (P, 2) [m]
    velocities: FloatArray  # (P, 2) [m/s], each point's cluster velocity, in the robot frame

    @staticmethod
    def none() -> MovingPoints:
        return MovingPoints(np.zeros((0, 2)), np.zeros((0, 2)))


class MovingObstacleTracker:
    """Per-episode state: the previous scan's clusters. :meth:`update` once per control step."""

    def __init__(
        self, cos: FloatArray, sin: FloatArray, config: TrackerConfig | None = None, *, compiled: bool = True
    ) -> None:
        self.cos, self.sin = np.ascontiguousarray(cos), np.ascontiguousarray(sin)
        self.config = config or TrackerConfig()
        self.compiled = compiled  # False: the numpy reference, step for step the same (tests compare the two)
        self._out = _TrackBuffers.of(len(cos))
        self._params = np.array([
            self.config.reach, self.config.cluster_gap, self.config.max_extent, self.config.max_speed,
            self.config.smoothing, self.config.min_speed, self.config.min_closing_speed,
            self.config.fit_radius, self.config.fit_residual, self.config.line_width,
        ])  # fmt: skip
        self.reset()

    def reset(self) -> None:
        self._centroids = np.zeros((0, 2))  # odometry frame [m]
        self._velocities = np.zeros((0, 2))  # [m/s]
        self._measured = np.zeros(0, dtype=np.bool_)  # whether each velocity was measured yet
        self._fits = np.zeros((0, 2))  # each cluster's circle centre (odometry frame) [m] ...
        self._fit_ok = np.zeros(0, dtype=np.bool_)  # ... where its points lie on a circle
        self._straight = np.zeros(0, dtype=np.bool_)  # whether each cluster's points lie on a line
        self._ranges = np.zeros(0)  # the last scan [m] and the pose it was taken from
        self._pose = (0.0, 0.0, 0.0)
        self._clusters: list[tuple[int, int]] | NDArray[np.int64] = []  # [start, end) beam indices
        self._time: float | None = None
        self._ghosts: list[_Ghost] = []  # moving objects last seen before they left the field of view

    def update(self, ranges: FloatArray, pose: tuple[float, float, float], time: float) -> MovingPoints:
        """Track the clusters of ``ranges`` seen from ``pose`` (x, y, yaw in the odometry frame) at
        ``time`` [s]; the points of the clusters closing in, with their velocities."""
        ranges = np.ascontiguousarray(ranges, dtype=np.float64)
        if self.compiled:
            return self._update_compiled(ranges, (float(pose[0]), float(pose[1]), float(pose[2])), time)
        cfg = self.config
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        clusters, centroids, partial = scan_clusters(ranges, pose, cfg, self.cos, self.sin)
        fits, fit_ok, normals, straight = shape_fits(
            ranges, pose, cfg, self.cos, self.sin, clusters, centroids
        )
        velocities = np.zeros_like(centroids)
        measured_now = np.zeros(len(centroids), dtype=np.bool_)
        dt = None if self._time is None else time - self._time
        seen_again = np.zeros(len(self._centroids), dtype=np.bool_)
        if dt is not None and dt > 0 and len(self._centroids) and len(centroids):
            diff = centroids[:, None, :] - self._centroids[None, :, :]
            d = np.sqrt((diff * diff).sum(axis=2))
            nearest = d.argmin(axis=1)
            matched = d[np.arange(len(centroids)), nearest] <= cfg.max_speed * dt
            measured = (centroids - self._centroids[nearest]) / dt
            fitted = fit_ok & self._fit_ok[nearest]  # both views round: their centres moved so
            measured[fitted] = (fits[fitted] - self._fits[nearest[fitted]]) / dt
            previous = self._velocities[nearest]
            measured_before = self._measured[nearest]
            scanned = self._scan_match(
                ranges, pose, clusters, nearest, matched & (partial | ~fitted), measured, dt
            )
            line = straight & self._straight[nearest] & ~scanned  # only the motion across the line is seen
            across = measured[line, 0] * normals[line, 0] + measured[line, 1] * normals[line, 1]
            measured[line] = across[:, None] * normals[line]
            smoothed = np.where(
                measured_before[:, None],
                cfg.smoothing * measured + (1.0 - cfg.smoothing) * previous,
                measured,
            )  # a track's first measurement is taken as it is, not averaged with "no velocity yet"
            whole = ~partial | scanned  # a cut-off view's centroid moves as the cut moves
            velocities[matched & whole] = smoothed[matched & whole]
            measured_now[matched & whole] = True
            carried = matched & partial & ~scanned & measured_before  # not measured: keeps its track's
            velocities[carried] = previous[carried]
            measured_now[carried] = True
            seen_again[nearest[matched]] = True
        self._remember_the_unseen(seen_again, time, (x, y, yaw))
        self._centroids, self._velocities, self._time = centroids, velocities, time
        self._measured = measured_now
        self._fits, self._fit_ok, self._straight = fits, fit_ok, straight
        self._ranges, self._pose, self._clusters = ranges, (x, y, yaw), clusters
        closing = self._closing(clusters, ranges, centroids, velocities, (x, y), (c, s))
        closing = _join(closing, self._edge_phantoms())
        return _join(closing, self._ghost_points(time, (x, y), (c, s)))

    def _scan_match(
        self,
        ranges: FloatArray,
        pose: tuple[float, float, float],
        clusters: list[tuple[int, int]],
        nearest: NDArray[np.int64],
        candidates: NDArray[np.bool_],
        measured: FloatArray,
        dt: float,
    ) -> NDArray[np.bool_]:
        """Which ``candidates`` clusters :func:`~prsa_cli.safety._kernels.scan_match` measured by
        matching their points to the previous view of track ``nearest``; their ``measured``
        velocity [m/s] is overwritten in place with the match's displacement over ``dt`` [s]."""
        from prsa_cli.safety._kernels import scan_match

        match = getattr(scan_match, "py_func", scan_match)
        here, before = np.array(pose, dtype=np.float64), np.array(self._pose, dtype=np.float64)
        scanned = np.zeros(len(measured), dtype=np.bool_)
        if self.config.match_residual <= 0.0:
            return scanned
        for k in np.flatnonzero(candidates):
            j = nearest[k]
            t0 = self._velocities[j] * dt if self._measured[j] else np.zeros(2)
            (a, b), (pa, pb) = clusters[k], self._clusters[j]
            tx, ty, scanned[k] = match(
                ranges, self.cos, self.sin, here, a, b, self._ranges, before, int(pa), int(pb),
                float(t0[0]), float(t0[1]), self.config.match_residual,
            )  # fmt: skip
            if scanned[k]:
                measured[k] = tx / dt, ty / dt
        return scanned

    def _update_compiled(
        self, ranges: FloatArray, pose: tuple[float, float, float], time: float
    ) -> MovingPoints:
        """:meth:`update` with its three array parts in one compiled call (:func:`track_kernel`)."""
        from prsa_cli.safety._kernels import track_kernel

        x, y, yaw = pose
        o = self._out
        dt = -1.0 if self._time is None else time - self._time
        seen_again = o.seen_again[: len(self._centroids)]
        clusters = np.asarray(self._clusters, dtype=np.int64).reshape(-1, 2)
        previous_starts, previous_ends = clusters[:, 0].copy(), clusters[:, 1].copy()
        n_c, n_p = track_kernel(
            ranges, self.cos, self.sin, np.array(pose), self._params, self._centroids, self._velocities,
            self._measured, self._fits, self._fit_ok, self._straight, dt, o.starts, o.ends, o.centroids,
            o.partial, o.fits, o.fit_ok, o.normals, o.straight, o.velocities, o.measured, seen_again,
            o.points, o.point_velocities, self._ranges, np.array(self._pose, dtype=np.float64),
            previous_starts, previous_ends, self.config.match_residual,
        )  # fmt: skip
        self._remember_the_unseen(seen_again, time, pose)
        self._centroids, self._velocities = o.centroids[:n_c].copy(), o.velocities[:n_c].copy()
        self._measured, self._time = o.measured[:n_c].copy(), time
        self._fits, self._fit_ok = o.fits[:n_c].copy(), o.fit_ok[:n_c].copy()
        self._straight = o.straight[:n_c].copy()
        self._ranges, self._pose = ranges, pose
        self._clusters = np.stack([o.starts[:n_c], o.ends[:n_c]], axis=1)
        closing = (
            MovingPoints(o.points[:n_p].copy(), o.point_velocities[:n_p].copy())
            if n_p
            else MovingPoints.none()
        )
        closing = _join(closing, self._edge_phantoms())
        return _join(closing, self._ghost_points(time, (x, y), (math.cos(yaw), math.sin(yaw))))

    def _edge_phantoms(self) -> MovingPoints:
        """Phantom points for the unseen part of each closing cluster cut by the field's edge.

        An object at the edge of the field shows only the part inside it; the rest, which is
        what reaches a robot standing beside its path, is outside (docs/safety.md, D2). So the
        cluster is continued beyond the edge at the edge beam's range, over ``edge_extent``
        metres of arc, and the phantoms move with the cluster's velocity.
        """
        cfg = self.config
        n, m = len(self._ranges), len(self._velocities)
        if cfg.edge_extent <= 0.0 or m == 0 or n == 0:
            return MovingPoints.none()
        # clusters are in beam order: only the first can start at beam 0, only the last end at n
        at_edge = sorted({k for k in (0, m - 1) if self._clusters[k][0] == 0 or self._clusters[k][1] == n})
        if not at_edge:
            return MovingPoints.none()
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        closing = _closing_mask(self._centroids[at_edge], self._velocities[at_edge], (x, y), cfg)
        points, vels = [], []
        for k in np.asarray(at_edge)[closing]:
            a, b = (int(v) for v in self._clusters[k])
            local = self._phantoms_of(a, b, self._ranges)
            if not len(local):
                continue
            vel = self._velocities[k]
            v_robot = np.array([c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1]])
            points.append(local)
            vels.append(np.broadcast_to(v_robot, local.shape))
        if not points:
            return MovingPoints.none()
        return MovingPoints(np.concatenate(points), np.ascontiguousarray(np.concatenate(vels)))

    def _phantoms_of(self, a: int, b: int, ranges: FloatArray) -> FloatArray:
        """(k, 2) [m] robot frame: the continuation of cluster [a, b) beyond the field's edge."""
        cfg, n = self.config, len(ranges)
        if cfg.edge_extent <= 0.0 or not (a == 0 or b == n):
            return np.zeros((0, 2))
        half_fov = math.atan2(float(self.sin[-1]), float(self.cos[-1]))  # the last beam's bearing
        step = half_fov - math.atan2(float(self.sin[-2]), float(self.cos[-2]))  # between beams
        out = []
        for edge, beam, sign in ((a == 0, 0, -1.0), (b == n, n - 1, 1.0)):
            if not edge:
                continue
            r = float(ranges[beam])
            count = max(1, math.ceil(cfg.edge_extent / cfg.edge_spacing))
            arc = min(cfg.edge_extent / max(r, 1e-6), math.pi - half_fov)  # not round the back
            bearings = sign * (half_fov + step + np.linspace(0.0, arc, count))
            out.append(np.stack([r * np.cos(bearings), r * np.sin(bearings)], axis=1))
        return np.concatenate(out)

    def _remember_the_unseen(
        self, seen_again: NDArray[np.bool_], time: float, pose: tuple[float, float, float]
    ) -> None:
        """Moving clusters of the last scan not seen in this one, now outside the field of view,
        become ghosts: extrapolated for ``memory`` seconds (the robot turned away from them)."""
        cfg = self.config
        x, y, yaw = pose
        half_fov = math.atan2(float(self.sin[-1]), float(self.cos[-1]))
        self._ghosts = [g for g in self._ghosts if time - g.seen <= cfg.memory]
        if self._time is None or not len(self._velocities):
            return  # no last scan, or nothing in it: no ghost to make
        speed = np.hypot(self._velocities[:, 0], self._velocities[:, 1])
        for i in np.flatnonzero(~seen_again & (speed >= cfg.min_speed)):
            vel = self._velocities[i]
            centre = self._centroids[i] + vel * (time - self._time)
            bearing = math.atan2(centre[1] - y, centre[0] - x) - yaw
            bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
            if abs(bearing) > half_fov:  # out of sight, not gone: a scan would have shown it
                self._ghosts.append(_Ghost(self._cluster_points(int(i)), vel.copy(), self._time))

    def _cluster_points(self, i: int) -> FloatArray:
        """The points of the last scan's cluster ``i`` in the odometry frame [m]."""
        a, b = self._clusters[i]
        x, y, yaw = self._pose
        c, s = math.cos(yaw), math.sin(yaw)
        r = self._ranges[a:b]
        local = np.stack([r * self.cos[a:b], r * self.sin[a:b]], axis=1)
        local = np.concatenate([local, self._phantoms_of(int(a), int(b), self._ranges)])
        lx, ly = local[:, 0], local[:, 1]
        return np.stack([x + c * lx - s * ly, y + s * lx + c * ly], axis=1)

    def _ghost_points(
        self, time: float, robot: tuple[float, float], rotation: tuple[float, float]
    ) -> MovingPoints:
        if not self._ghosts:
            return MovingPoints.none()
        c, s = rotation
        to_robot = np.array([[c, -s], [s, c]])  # world -> robot frame (applied on the right)
        points, vels = [], []
        for g in self._ghosts:
            where = g.points + g.velocity * (time - g.seen) - robot
            points.append(where @ to_robot)
            v_robot = g.velocity @ to_robot
            vels.append(np.broadcast_to(v_robot, where.shape))
        return MovingPoints(np.concatenate(points), np.ascontiguousarray(np.concatenate(vels)))

    def _closing(
        self,
        clusters: list[tuple[int, int]],
        ranges: FloatArray,
        centroids: FloatArray,
        velocities: FloatArray,
        robot: tuple[float, float],
        rotation: tuple[float, float],
    ) -> MovingPoints:
        c, s = rotation
        if not velocities.any():
            return MovingPoints.none()
        closing = _closing_mask(centroids, velocities, robot, self.config)
        points, vels = [], []
        for k in np.flatnonzero(closing):
            (a, b), vel = clusters[k], velocities[k]
            v_robot = np.array([c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1]])  # into the robot frame
            points.append(np.stack([ranges[a:b] * self.cos[a:b], ranges[a:b] * self.sin[a:b]], axis=1))
            vels.append(np.broadcast_to(v_robot, (b - a, 2)))
        if not points:
            return MovingPoints.none()
        return MovingPoints(np.concatenate(points), np.ascontiguousarray(np.concatenate(vels)))


@dataclass(frozen=True)
class _TrackBuffers:
    """Preallocated outputs of :func:`~prsa_cli.safety._kernels.track_kernel` (N beams)."""

    starts: NDArray[np.int64]
    ends: NDArray[np.int64]
    centroids: FloatArray
    partial: NDArray[np.bool_]
    fits: FloatArray
    fit_ok: NDArray[np.bool_]
    normals: FloatArray
    straight: NDArray[np.bool_]
    velocities: FloatArray
    measured: NDArray[np.bool_]
    seen_again: NDArray[np.bool_]
    points: FloatArray  # the closing points, robot frame [m]
    point_velocities: FloatArray  # [m/s]

    @staticmethod
    def of(n: int) -> _TrackBuffers:
        def xy() -> FloatArray:
            return np.empty((n, 2))

        def flags() -> NDArray[np.bool_]:
            return np.empty(n, dtype=np.bool_)

        return _TrackBuffers(
            starts=np.empty(n, dtype=np.int64), ends=np.empty(n, dtype=np.int64), centroids=xy(),
            partial=flags(), fits=xy(), fit_ok=flags(), normals=xy(),
            straight=flags(), velocities=xy(), measured=flags(), seen_again=flags(), points=xy(),
            point_velocities=xy(),
        )  # fmt: skip


@dataclass(frozen=True)
class _Ghost:
    points: FloatArray  # (n, 2) odometry frame when last seen [m]
    velocity: FloatArray  # (2,) [m/s]
    seen: float  # [s]


def _closing_mask(
    centroids: FloatArray, velocities: FloatArray, robot: tuple[float, float], cfg: TrackerConfig
) -> NDArray[np.bool_]:
    """Which clusters are closing in: fast enough, and not moving away from the robot faster than
    ``min_closing_speed`` (the numpy reference of the test in ``closing_points_kernel``)."""
    towards = np.asarray(robot) - centroids
    distance = np.maximum(np.hypot(towards[:, 0], towards[:, 1]), 1e-9)
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    return np.asarray(
        (speed >= cfg.min_speed) & ((velocities * towards).sum(axis=1) / distance >= cfg.min_closing_speed)
    )


def _join(a: MovingPoints, b: MovingPoints) -> MovingPoints:
    if not b.points.size:
        return a
    if not a.points.size:
        return b
    return MovingPoints(np.concatenate([a.points, b.points]), np.concatenate([a.velocities, b.velocities]))
