"""numba kernel of the shield's search: which candidate arcs keep their clearance.

One call checks every candidate (v, ω) arc against the scan points within reach and
stops at the first violation of each arc, so a decision costs tens of microseconds
instead of the milliseconds of one array expression over all candidates, samples and
points. :meth:`prsa_cli.safety.shield.SafetyShield.admissible` is the reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from prsa_cli.simulator._kernels import _jit  # njit(cache=True, nogil=True), in-memory fallback

SCAN_MATCH_ITERATIONS = 4  # Gauss-Newton steps: displacements are centimetres a scan
SCAN_MATCH_MIN_POINTS = 4  # fewer matched points measure nothing
SCAN_MATCH_CONDITION = 0.1  # a weaker direction than this share of the strongest is unmeasured


@_jit
def admissible_kernel(
    arcs: NDArray[np.float64],  # (C, S, 2) predicted centre positions of each candidate [m]
    moving: NDArray[np.bool_],  # (C,) v > 0 (a standing rotation is always admissible)
    points: NDArray[np.float64],  # (P, 2) scan points within reach [m]
    clearance2: float,  # [m^2]
    out: NDArray[np.bool_],  # (C,)
) -> None:
    n_c, n_s, _ = arcs.shape
    n_p = points.shape[0]
    for c in range(n_c):
        ok = True
        if moving[c]:
            for s in range(n_s):
                x, y = arcs[c, s, 0], arcs[c, s, 1]
                for p in range(n_p):
                    dx, dy = x - points[p, 0], y - points[p, 1]
                    if dx * dx + dy * dy < clearance2:
                        ok = False
                        break
                if not ok:
                    break
        out[c] = ok


@_jit
def conflict_kernel(
    paths: NDArray[np.float64],  # (C, K, 2) the centre at each instant when the candidate is kept [m]
    times: NDArray[np.float64],  # (K,) the instants [s]
    ok: NDArray[np.bool_],  # (C,) candidates to check (the statically admissible ones)
    points: NDArray[np.float64],  # (P, 2) moving points at time 0 [m]
    velocities: NDArray[np.float64],  # (P, 2) their velocities [m/s]
    clearance2: float,  # [m^2]
    out: NDArray[np.float64],  # (C,) first conflict time [s]; inf: none; -inf: not checked
) -> None:
    n_c, n_k, _ = paths.shape
    n_p = points.shape[0]
    for c in range(n_c):
        if not ok[c]:
            out[c] = -np.inf
            continue
        first = np.inf
        for k in range(n_k):
            t = times[k]
            x, y = paths[c, k, 0], paths[c, k, 1]
            for p in range(n_p):
                dx = x - (points[p, 0] + velocities[p, 0] * t)
                dy = y - (points[p, 1] + velocities[p, 1] * t)
                if dx * dx + dy * dy < clearance2:
                    first = t
                    break
            if first < np.inf:
                break
        out[c] = first


@_jit
def cluster_moments(
    ranges: NDArray[np.float64],
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],
    c: float,
    s: float,
    a: int,
    b: int,
    cx: float,
    cy: float,
) -> tuple[float, float, float, float, float, float]:
    """Sums over a cluster's points (odometry frame, about the centroid, for well-conditioned
    fits) of x², xy, y², xz, yz and z, where z = x² + y²: what circle_fit and line_fit solve."""
    sxx, sxy, syy, sxz, syz, sz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(a, b):
        lx, ly = ranges[i] * cos[i], ranges[i] * sin[i]
        x = pose[0] + c * lx - s * ly - cx
        y = pose[1] + s * lx + c * ly - cy
        z = x * x + y * y
        sxx += x * x
        sxy += x * y
        syy += y * y
        sxz += x * z
        syz += y * z
        sz += z
    return sxx, sxy, syy, sxz, syz, sz


@_jit
def circle_fit(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,) x [m], y [m], yaw [rad]
    c: float,  # cos(yaw), sin(yaw): computed once per scan, by the caller
    s: float,
    a: int,  # the cluster's beams [a, b)
    b: int,
    cx: float,  # [m] its centroid, odometry frame
    cy: float,
    moments: tuple[float, float, float, float, float, float],  # cluster_moments of the cluster
    max_radius: float,  # [m] a larger circle is no object's outline (a flat face: no circle)
    max_residual: float,  # [m] RMS distance of the points from the circle; 0: no fit
) -> tuple[float, float, bool]:
    """The centre (odometry frame) of the circle through a cluster's points, by Kåsa's algebraic
    least-squares fit, and whether it is a valid outline: at least 5 points, radius and RMS
    residual within bounds, the centre behind the visible points (farther than their centroid).
    Unlike the centroid of the visible arc, it stays put when the robot moves round a round object."""
    n = b - a
    if max_residual <= 0.0 or n < 5:
        return cx, cy, False
    sxx, sxy, syy, sxz, syz, sz = moments
    det = sxx * syy - sxy * sxy
    if not det > 1e-9 * (sxx + syy) * (sxx + syy):  # collinear: a straight face
        return cx, cy, False
    ux = 0.5 * (sxz * syy - syz * sxy) / det
    uy = 0.5 * (syz * sxx - sxz * sxy) / det
    r2 = sz / n + ux * ux + uy * uy
    if r2 > max_radius * max_radius:
        return cx, cy, False
    r = np.sqrt(r2)
    squares = 0.0
    for i in range(a, b):
        lx, ly = ranges[i] * cos[i], ranges[i] * sin[i]
        dx = pose[0] + c * lx - s * ly - cx - ux
        dy = pose[1] + s * lx + c * ly - cy - uy
        d = np.sqrt(dx * dx + dy * dy) - r
        squares += d * d
    if squares > max_residual * max_residual * n:
        return cx, cy, False
    fx, fy = cx + ux, cy + uy
    behind = (fx - pose[0]) ** 2 + (fy - pose[1]) ** 2 > (cx - pose[0]) ** 2 + (cy - pose[1]) ** 2
    return fx, fy, behind


@_jit
def eigenvector(a: float, b: float, d: float, eigenvalue: float) -> tuple[float, float]:
    """An eigenvector (not normalised) of the symmetric [[a, b], [b, d]] for ``eigenvalue``: the
    normal of whichever row of (M - eigenvalue I) is longer. No trigonometry, so it rounds alike
    in compiled and plain Python."""
    ax, ay = b, eigenvalue - a
    bx, by = eigenvalue - d, b
    if ax * ax + ay * ay >= bx * bx + by * by:
        return ax, ay
    return bx, by


@_jit
def line_fit(
    moments: tuple[float, float, float, float, float, float],  # cluster_moments of the cluster
    n: int,  # its points
    max_width: float,  # [m] RMS distance of the points from their line; 0: no line
) -> tuple[float, float, bool]:
    """The unit normal (odometry frame) of the straight line through a cluster's points (their
    principal axis), and whether they lie on it: at least 3 points within ``max_width`` RMS. A
    straight piece moving along itself looks the same (the aperture problem): a wall seen at a
    grazing angle breaks into such pieces, and their centroids slide along it as the robot moves."""
    if max_width <= 0.0 or n < 3:
        return 0.0, 0.0, False
    sxx, sxy, syy = moments[0], moments[1], moments[2]
    half = 0.5 * (sxx - syy)
    smallest = 0.5 * (sxx + syy) - np.sqrt(half * half + sxy * sxy)  # the least eigenvalue
    if smallest > max_width * max_width * n:
        return 0.0, 0.0, False
    nx, ny = eigenvector(sxx, sxy, syy, smallest)
    norm = np.sqrt(nx * nx + ny * ny)
    if not norm > 0.0:  # the points are one point
        return 0.0, 0.0, False
    return nx / norm, ny / norm, True


@_jit
def cluster_kernel(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],  # (N,) beam directions in the robot frame
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,) x [m], y [m], yaw [rad]
    reach: float,  # [m]
    gap: float,  # [m]
    max_extent: float,  # [m]
    starts: NDArray[np.int64],  # (N,) out: [start, end) of each trackable cluster
    ends: NDArray[np.int64],
    centroids: NDArray[np.float64],  # (N, 2) out: odometry frame [m]
    partial: NDArray[np.bool_],  # (N,) out: cut by the field's edge or by a nearer neighbour
    fit_radius: float,  # [m] as circle_fit's max_radius
    fit_residual: float,  # [m] as circle_fit's max_residual (0: no fit)
    fits: NDArray[np.float64],  # (N, 2) out: circle_fit's centre, odometry frame [m]
    fit_ok: NDArray[np.bool_],  # (N,) out: whether it is valid
    line_width: float,  # [m] as line_fit's max_width (0: no line)
    normals: NDArray[np.float64],  # (N, 2) out: line_fit's normal
    straight: NDArray[np.bool_],  # (N,) out: whether the points lie on a line
) -> int:
    """The trackable clusters of one scan (:func:`prsa_cli.safety.scan_clusters.cluster_spans`
    and what :meth:`~prsa_cli.safety.obstacle_tracking.MovingObstacleTracker.update` derives
    from them, in one pass)."""
    n = ranges.shape[0]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    count = 0
    i = 0
    while i < n:
        if ranges[i] >= reach:
            i += 1
            continue
        a = i
        sx = 0.0
        sy = 0.0
        while True:
            lx, ly = ranges[i] * cos[i], ranges[i] * sin[i]
            sx += pose[0] + c * lx - s * ly
            sy += pose[1] + s * lx + c * ly
            i += 1
            if i >= n or ranges[i] >= reach or abs(ranges[i] - ranges[i - 1]) > gap:
                break
        b = i
        dx = ranges[b - 1] * cos[b - 1] - ranges[a] * cos[a]
        dy = ranges[b - 1] * sin[b - 1] - ranges[a] * sin[a]
        if dx * dx + dy * dy <= max_extent * max_extent:
            starts[count] = a
            ends[count] = b
            centroids[count, 0] = sx / (b - a)
            centroids[count, 1] = sy / (b - a)
            left = a == 0 or ranges[a - 1] < ranges[a]
            right = b == n or ranges[b] < ranges[b - 1]
            partial[count] = left or right
            cx, cy = centroids[count, 0], centroids[count, 1]
            moments = cluster_moments(ranges, cos, sin, pose, c, s, a, b, cx, cy)  # one pass, both fits
            fx, fy, ok = circle_fit(
                ranges, cos, sin, pose, c, s, a, b, cx, cy, moments, fit_radius, fit_residual
            )
            fits[count, 0], fits[count, 1], fit_ok[count] = fx, fy, ok
            nx, ny, line = line_fit(moments, b - a, line_width)
            normals[count, 0], normals[count, 1], straight[count] = nx, ny, line
            count += 1
    return count


@_jit
def command_clear_kernel(
    v: float,  # [m/s] the command (v > 0)
    w: float,  # [rad/s]
    length: float,  # [m] along the arc: one step, then braking (SafetyShield.horizon)
    samples: int,  # positions checked along it, 0..length
    ranges: NDArray[np.float64],  # (N,) the scan [m]
    cos: NDArray[np.float64],  # (N,) beam directions in the robot frame
    sin: NDArray[np.float64],
    reach: float,  # [m] beams at or beyond this are not points
    clearance2: float,  # [m^2]
) -> bool:
    """:meth:`~prsa_cli.safety.shield.SafetyShield.admissible` of the command, on the scan itself:
    the same arc (as ``np.linspace``) and points, without building either as arrays."""
    kappa = w / v
    step = length / (samples - 1)
    n = ranges.shape[0]
    for k in range(samples):
        s = length if k == samples - 1 else k * step
        if abs(kappa) < 1e-9:
            x, y = s, 0.0
        else:
            x, y = np.sin(kappa * s) / kappa, (1.0 - np.cos(kappa * s)) / kappa
        for i in range(n):
            r = ranges[i]
            if r >= reach:
                continue
            dx, dy = x - r * cos[i], y - r * sin[i]
            if dx * dx + dy * dy < clearance2:
                return False
    return True


@_jit
def scan_points_kernel(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    reach: float,  # [m]
    out: NDArray[np.float64],  # (N, 2) out: the points within reach, robot frame [m]
) -> int:
    """How many beams end within ``reach``; their points fill ``out`` in beam order."""
    count = 0
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if r < reach:
            out[count, 0] = r * cos[i]
            out[count, 1] = r * sin[i]
            count += 1
    return count


@_jit
def match_kernel(
    centroids: NDArray[np.float64],  # (M, 2) this scan's cluster centroids, odometry frame [m]
    partial: NDArray[np.bool_],  # (M,) seen only in part: no velocity from it
    previous: NDArray[np.float64],  # (L, 2) the last scan's centroids [m]
    previous_velocities: NDArray[np.float64],  # (L, 2) [m/s]
    previous_measured: NDArray[np.bool_],  # (L,)
    dt: float,  # [s] between the scans (> 0)
    max_speed: float,  # [m/s]
    smoothing: float,  # weight of the newest measurement
    velocities: NDArray[np.float64],  # (M, 2) out [m/s] (zero where not measured)
    measured: NDArray[np.bool_],  # (M,) out
    seen_again: NDArray[np.bool_],  # (L,) out: matched by some cluster of this scan
    fits: NDArray[np.float64],  # (M, 2) circle_fit's centres [m]
    fit_ok: NDArray[np.bool_],  # (M,)
    previous_fits: NDArray[np.float64],  # (L, 2) the last scan's [m]
    previous_fit_ok: NDArray[np.bool_],  # (L,)
    normals: NDArray[np.float64],  # (M, 2) line_fit's normals
    straight: NDArray[np.bool_],  # (M,)
    previous_straight: NDArray[np.bool_],  # (L,)
    ranges: NDArray[np.float64],  # (N,) this scan [m], for scan_match
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,)
    starts: NDArray[np.int64],  # (M,) this scan's clusters [start, end)
    ends: NDArray[np.int64],
    previous_ranges: NDArray[np.float64],  # (N,) the last scan [m]
    previous_pose: NDArray[np.float64],  # (3,)
    previous_starts: NDArray[np.int64],  # (L,) its clusters
    previous_ends: NDArray[np.int64],
    match_residual: float,  # [m] scan_match's max_residual; 0: no scan matching
) -> None:
    """The matching of :meth:`~prsa_cli.safety.obstacle_tracking.MovingObstacleTracker.update`: each
    centroid to the nearest previous one (first of equals, as ``argmin``), if within
    ``max_speed * dt``; the same float operations as its numpy reference."""
    m, n_prev = centroids.shape[0], previous.shape[0]
    for j in range(n_prev):
        seen_again[j] = False
    for i in range(m):
        velocities[i, 0] = 0.0
        velocities[i, 1] = 0.0
        measured[i] = False
        best, nearest = np.inf, -1
        for j in range(n_prev):
            dx, dy = centroids[i, 0] - previous[j, 0], centroids[i, 1] - previous[j, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if d < best:
                best, nearest = d, j
        if nearest < 0 or not best <= max_speed * dt:
            continue
        seen_again[nearest] = True
        fitted = fit_ok[i] and previous_fit_ok[nearest]  # both views round: their centres moved so
        scanned = False
        if match_residual > 0.0 and (partial[i] or not fitted):
            tx, ty = 0.0, 0.0
            if previous_measured[nearest]:  # the search starts where the track predicts
                tx, ty = previous_velocities[nearest, 0] * dt, previous_velocities[nearest, 1] * dt
            tx, ty, scanned = scan_match(
                ranges, cos, sin, pose, starts[i], ends[i], previous_ranges, previous_pose,
                previous_starts[nearest], previous_ends[nearest], tx, ty, match_residual,
            )  # fmt: skip
            mx, my = tx / dt, ty / dt
        if not scanned:
            if partial[i]:  # a cut-off view's centroid moves with the cut: the track keeps its velocity
                if previous_measured[nearest]:
                    velocities[i, 0] = previous_velocities[nearest, 0]
                    velocities[i, 1] = previous_velocities[nearest, 1]
                    measured[i] = True
                continue
            if fitted:
                mx = (fits[i, 0] - previous_fits[nearest, 0]) / dt
                my = (fits[i, 1] - previous_fits[nearest, 1]) / dt
            else:
                mx = (centroids[i, 0] - previous[nearest, 0]) / dt
                my = (centroids[i, 1] - previous[nearest, 1]) / dt
            if straight[i] and previous_straight[nearest]:  # only the motion across the line is seen
                across = mx * normals[i, 0] + my * normals[i, 1]
                mx, my = across * normals[i, 0], across * normals[i, 1]
        if previous_measured[nearest]:
            mx = smoothing * mx + (1.0 - smoothing) * previous_velocities[nearest, 0]
            my = smoothing * my + (1.0 - smoothing) * previous_velocities[nearest, 1]
        velocities[i, 0] = mx
        velocities[i, 1] = my
        measured[i] = True


@_jit
def scan_match(
    ranges: NDArray[np.float64],  # (N,) this scan [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,) its pose, odometry frame
    a: int,  # the cluster's beams [a, b)
    b: int,
    previous: NDArray[np.float64],  # (N,) the last scan [m]
    previous_pose: NDArray[np.float64],  # (3,)
    pa: int,  # the matched cluster's beams in it [pa, pb)
    pb: int,
    tx: float,  # [m] the predicted translation (odometry frame), where the search starts
    ty: float,
    max_residual: float,  # [m] points farther from the last view are not on it (newly seen)
) -> tuple[float, float, bool]:
    """The translation that carries the last view of an object onto this one: each point of
    this cluster, moved back by the translation, is matched to the nearest segment of the last
    cluster's outline (the segments between its neighbouring beams), and the translation
    minimises the squared distances along the segments' normals (point-to-line ICP, a few
    Gauss-Newton steps). Points whose foot falls beyond every segment, or farther than
    ``max_residual``, lie on a part of the object the last scan did not see, and are left out,
    so a view that grows, shrinks or is cut by the field's edge still measures the motion.

    Returns the translation and whether at least ``SCAN_MATCH_MIN_POINTS`` points measured it.
    When the matched parts are straight (one face), motion along the face is invisible (the
    aperture problem): the translation is measured along the face's normal only, and keeps the
    prediction's component along the face."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    pc, ps = np.cos(previous_pose[2]), np.sin(previous_pose[2])
    outline = np.empty((max(pb - pa, 0), 2))  # the last view's points, odometry frame: once per call
    for j in range(pa, pb):
        ux, uy = previous[j] * cos[j], previous[j] * sin[j]
        outline[j - pa, 0] = previous_pose[0] + pc * ux - ps * uy
        outline[j - pa, 1] = previous_pose[1] + ps * ux + pc * uy
    for _ in range(SCAN_MATCH_ITERATIONS):
        h00, h01, h11, g0, g1 = 0.0, 0.0, 0.0, 0.0, 0.0
        used = 0
        for i in range(a, b):
            lx, ly = ranges[i] * cos[i], ranges[i] * sin[i]
            qx = pose[0] + c * lx - s * ly - tx
            qy = pose[1] + s * lx + c * ly - ty
            best, bnx, bny, residual = max_residual, 0.0, 0.0, 0.0
            found = False
            for j in range(pb - pa - 1):
                p1x, p1y = outline[j, 0], outline[j, 1]
                ex, ey = outline[j + 1, 0] - p1x, outline[j + 1, 1] - p1y
                length2 = ex * ex + ey * ey
                if not length2 > 1e-12:
                    continue
                along = ((qx - p1x) * ex + (qy - p1y) * ey) / length2
                if along < 0.0 or along > 1.0:
                    continue
                length = np.sqrt(length2)
                nx, ny = -ey / length, ex / length
                d = (qx - p1x) * nx + (qy - p1y) * ny
                if abs(d) <= best:
                    best, bnx, bny, found = abs(d), nx, ny, True
                    residual = d
            if not found:
                continue
            h00 += bnx * bnx
            h01 += bnx * bny
            h11 += bny * bny
            g0 += bnx * residual
            g1 += bny * residual
            used += 1
        if used < SCAN_MATCH_MIN_POINTS:
            return tx, ty, False
        half = 0.5 * (h00 - h11)
        spread = np.sqrt(half * half + h01 * h01)
        largest = 0.5 * (h00 + h11) + spread
        smallest = 0.5 * (h00 + h11) - spread
        if smallest < SCAN_MATCH_CONDITION * largest:  # one face: move along its normal only
            ex, ey = eigenvector(h00, h01, h11, largest)
            norm2 = ex * ex + ey * ey
            if not norm2 > 0.0:
                return tx, ty, False
            step = (ex * g0 + ey * g1) / (largest * norm2)
            tx += ex * step
            ty += ey * step
        else:
            det = h00 * h11 - h01 * h01
            tx += (h11 * g0 - h01 * g1) / det
            ty += (h00 * g1 - h01 * g0) / det
    return tx, ty, True


@_jit
def closing_points_kernel(
    starts: NDArray[np.int64],  # (M,) each cluster's beams [start, end)
    ends: NDArray[np.int64],
    centroids: NDArray[np.float64],  # (M, 2) odometry frame [m]
    velocities: NDArray[np.float64],  # (M, 2) [m/s]
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    robot: NDArray[np.float64],  # (2,) odometry frame [m]
    yaw: float,  # [rad]
    min_speed: float,  # [m/s] slower clusters are static
    min_closing_speed: float,  # [m/s] of the velocity's component towards the robot
    points: NDArray[np.float64],  # (N, 2) out: robot frame [m]
    point_velocities: NDArray[np.float64],  # (N, 2) out: robot frame [m/s]
) -> int:
    """The points of the clusters closing in on the robot, with their clusters' velocities
    turned into the robot frame; returns how many."""
    c, s = np.cos(yaw), np.sin(yaw)
    count = 0
    for k in range(starts.shape[0]):
        tx, ty = robot[0] - centroids[k, 0], robot[1] - centroids[k, 1]
        distance = max(np.hypot(tx, ty), 1e-9)
        vx, vy = velocities[k, 0], velocities[k, 1]
        if np.hypot(vx, vy) < min_speed or (vx * tx + vy * ty) / distance < min_closing_speed:
            continue
        rx, ry = c * vx + s * vy, -s * vx + c * vy
        for i in range(starts[k], ends[k]):
            points[count, 0] = ranges[i] * cos[i]
            points[count, 1] = ranges[i] * sin[i]
            point_velocities[count, 0] = rx
            point_velocities[count, 1] = ry
            count += 1
    return count


@_jit
def track_kernel(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,) x [m], y [m], yaw [rad], odometry frame
    params: NDArray[np.float64],  # reach, gap, max_extent, max_speed, smoothing, min_speed,
    # min_closing_speed, fit_radius, fit_residual, line_width
    previous: NDArray[np.float64],  # (L, 2) the last scan's centroids [m]
    previous_velocities: NDArray[np.float64],  # (L, 2) [m/s]
    previous_measured: NDArray[np.bool_],  # (L,)
    previous_fits: NDArray[np.float64],  # (L, 2) the last scan's circle centres [m]
    previous_fit_ok: NDArray[np.bool_],  # (L,)
    previous_straight: NDArray[np.bool_],  # (L,) the last scan's straight clusters
    dt: float,  # [s] since the last scan; <= 0: no last scan (nothing is matched)
    starts: NDArray[np.int64],  # (N,) out, as cluster_kernel
    ends: NDArray[np.int64],
    centroids: NDArray[np.float64],  # (N, 2) out
    partial: NDArray[np.bool_],  # (N,) out
    fits: NDArray[np.float64],  # (N, 2) out, as cluster_kernel's
    fit_ok: NDArray[np.bool_],  # (N,) out
    normals: NDArray[np.float64],  # (N, 2) out, as cluster_kernel's
    straight: NDArray[np.bool_],  # (N,) out
    velocities: NDArray[np.float64],  # (N, 2) out, as match_kernel
    measured: NDArray[np.bool_],  # (N,) out
    seen_again: NDArray[np.bool_],  # (L,) out
    points: NDArray[np.float64],  # (N, 2) out, as closing_points_kernel
    point_velocities: NDArray[np.float64],  # (N, 2) out
    previous_ranges: NDArray[np.float64],  # (N,) the last scan [m] (empty: none)
    previous_pose: NDArray[np.float64],  # (3,)
    previous_starts: NDArray[np.int64],  # (L,) its clusters [start, end)
    previous_ends: NDArray[np.int64],
    match_residual: float,  # [m] as match_kernel's
) -> tuple[int, int]:
    """One tracker step in one call (clusters, matching, closing points): the number of
    clusters and of closing points. Each part is the kernel above it, so the reference for
    each stays :mod:`prsa_cli.safety.obstacle_tracking`'s numpy code."""
    n_c = cluster_kernel(
        ranges, cos, sin, pose, params[0], params[1], params[2], starts, ends, centroids, partial,
        params[7], params[8], fits, fit_ok, params[9], normals, straight,
    )  # fmt: skip
    for i in range(n_c):
        velocities[i, 0] = 0.0
        velocities[i, 1] = 0.0
        measured[i] = False
    for j in range(previous.shape[0]):
        seen_again[j] = False
    if dt > 0.0 and previous.shape[0] > 0 and n_c > 0:
        match_kernel(
            centroids[:n_c], partial[:n_c], previous, previous_velocities, previous_measured, dt,
            params[3], params[4], velocities[:n_c], measured[:n_c], seen_again, fits[:n_c], fit_ok[:n_c],
            previous_fits, previous_fit_ok, normals[:n_c], straight[:n_c], previous_straight, ranges, cos,
            sin, pose, starts[:n_c], ends[:n_c], previous_ranges, previous_pose, previous_starts,
            previous_ends, match_residual,
        )  # fmt: skip
    moving = False
    for i in range(n_c):
        if velocities[i, 0] != 0.0 or velocities[i, 1] != 0.0:
            moving = True
            break
    n_p = 0
    if moving:
        n_p = closing_points_kernel(
            starts[:n_c], ends[:n_c], centroids[:n_c], velocities[:n_c], ranges, cos, sin, pose[:2],
            pose[2], params[5], params[6], points, point_velocities,
        )  # fmt: skip
    return n_c, n_p


@_jit
def choose_kernel(
    candidates: NDArray[np.float64],  # (C, 2) (v [m/s], w [rad/s])
    v_cmd: float,
    w_cmd: float,
    scale: NDArray[np.float64],  # (2,) the metric's normalisation (v_max, w_max)
    ok: NDArray[np.bool_],  # (C,) statically admissible
    ttc: NDArray[np.float64],  # (C,) first conflict time [s] (inf: none)
    last: int,  # the candidate chosen last step to escape a conflict; -1: none
    tolerance: float,  # [s] escape_tolerance
) -> tuple[int, float]:
    """The shield's choice among the candidates (:meth:`SafetyShield.filter`'s numpy code, in
    one pass): the index (-1 if none is admissible) and the latest conflict time."""
    latest = -np.inf
    for c in range(candidates.shape[0]):
        if ok[c] and ttc[c] > latest:
            latest = ttc[c]
    if latest == -np.inf:
        return -1, latest
    threshold = latest if latest == np.inf else latest - tolerance
    if latest < np.inf and last >= 0 and ok[last] and ttc[last] >= threshold:
        return last, latest
    best, best_cost = -1, np.inf
    for c in range(candidates.shape[0]):
        if ok[c] and ttc[c] >= threshold:
            dv = (candidates[c, 0] - v_cmd) / scale[0]
            dw = (candidates[c, 1] - w_cmd) / scale[1]
            cost = dv * dv + dw * dw
            if best < 0 or cost < best_cost:
                best, best_cost = c, cost
    return best, latest
