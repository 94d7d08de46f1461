"""Compiled hot paths of the simulator: sonar ray casting, collision resolution, occlusion.

numpy broadcasting over (B, N, rays, shapes) is memory-bound on its temporaries here
(≈ 46,000 robot-steps/s on these 2-core machines); these ``numba`` loops over flat arrays run 13–21×
faster. Each kernel is parallel over worlds × robots, culls shapes beyond sonar range,
and reads the wall segments shared by every world of a map. ``cache=True`` compiles
once per machine. There is exactly one implementation of each; the simulator calls
them for a single env (B = 1) and for 1024 worlds alike.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numba as nb
import numpy as np
from numpy.typing import NDArray

from formation_env.geometry import _crosses, point_segment_sq, segment_offset
from formation_env.jit import serial_and_parallel
from formation_env.kinematics import arc_step, limit_step, scale_command, wrap_scalar

__all__ = [
    "MAX_SUBSTEPS",
    "SUBSTEP_FRACTION",
    "cast_sonar",
    "compiled",
    "leader_occluded",
    "move",
    "sonar_rays",
    "write_observations",
]

_EPS = 1e-12
#: Below this many robots in a batch the serial compilation is used: thread start-up
#: costs more than it saves (and a busy second core makes it worse).
PARALLEL_MIN_ROBOTS = 256


@nb.njit(cache=True, inline="always")
def _ray_circle(
    ox: float, oy: float, ux: float, uy: float, cx: float, cy: float, r: float
) -> float:
    """Distance along a unit ray to a circle; 0 from inside; inf on a miss."""
    fx, fy = ox - cx, oy - cy
    b = fx * ux + fy * uy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    if b > 0.0:  # circle behind the ray's origin
        return math.inf
    disc = b * b - c
    if disc < 0.0:
        return math.inf
    return -b - math.sqrt(disc)


@nb.njit(cache=True, inline="always")
def _from_segment(px: float, py: float, segments: NDArray, k: int) -> tuple:
    """Vector ``(dx, dy)`` from the point of segment k nearest to (px, py) to the point."""
    return segment_offset(px, py, segments[k, 0], segments[k, 1], segments[k, 2], segments[k, 3])


@nb.njit(cache=True, inline="always")
def _ray_segment(
    ox: float, oy: float, ux: float, uy: float, x1: float, y1: float, x2: float, y2: float
) -> float:
    """Distance along a unit ray to a segment; inf on a miss or when parallel."""
    ex, ey = x2 - x1, y2 - y1
    den = ux * ey - uy * ex
    if abs(den) < _EPS:
        return math.inf
    wx, wy = x1 - ox, y1 - oy
    t = (wx * ey - wy * ex) / den
    s = (wx * uy - wy * ux) / den
    if t < 0.0 or s < 0.0 or s > 1.0:
        return math.inf
    return t


def _cast_sonar(
    pose: NDArray,
    ray_xy: NDArray,
    ray_angle: NDArray,
    rays_per_cone: int,
    circles: NDArray,
    segments: NDArray,
    robot_radius: float,
    max_range: float,
    out: NDArray,
) -> None:
    """Nearest echo of every sonar cone of every robot of every world.

    Per robot, the shapes within reach (``max_range`` plus the sonars' offset) are
    gathered once, each with the angular window (as a cosine bound on the direction
    seen from the robot's centre) outside which no ray of a cone can hit it. A cone
    then casts its rays only against the shapes whose window it overlaps: the same
    ranges as testing every ray against every shape, bit for bit, at about half the
    cost. Ray directions are rotated from precomputed cosines (no trigonometry per ray).

    Args:
        pose: Robot poses, shape (B, R, 3) [m, m, rad].
        ray_xy: Ray origins in the robot frame, shape (M, 2) [m], M = cones × rays,
            cone-major.
        ray_angle: Ray headings in the robot frame, shape (M,) [rad].
        rays_per_cone: Rays per cone; ``out`` holds the minimum over them.
        circles: Obstacles ``[x, y, r]`` per world, shape (B, K, 3) [m].
        segments: Walls ``[x1, y1, x2, y2]`` shared by all worlds, shape (S, 4) [m].
        robot_radius: Other robots are discs of this radius [m].
        max_range: No echo reads this [m]; shapes beyond it are culled.
        out: Written with the ranges, shape (B, R, M // rays_per_cone) [m].
    """
    B, R = pose.shape[0], pose.shape[1]
    M = ray_xy.shape[0]
    P = rays_per_cone
    C = M // P
    K = circles.shape[1]
    S = segments.shape[0]
    reach = max_range + 0.5  # sonars sit < 0.3 m from the centre
    ca = np.cos(ray_angle)
    sa = np.sin(ray_angle)
    cone_c = np.empty(C)
    cone_s = np.empty(C)
    half = 0.0
    mount = 0.0
    for k in range(C):
        lo = ray_angle[k * P]
        hi = ray_angle[k * P]
        for p in range(k * P, (k + 1) * P):
            lo = min(lo, ray_angle[p])
            hi = max(hi, ray_angle[p])
            mount = max(mount, math.sqrt(ray_xy[p, 0] ** 2 + ray_xy[p, 1] ** 2))
        mid = 0.5 * (lo + hi)
        cone_c[k] = math.cos(mid)
        cone_s[k] = math.sin(mid)
        half = max(half, 0.5 * (hi - lo))
    ch, sh = math.cos(half), math.sin(half)
    for flat in nb.prange(B * R):
        b = flat // R
        i = flat % R
        x, y, th = pose[b, i, 0], pose[b, i, 1], pose[b, i, 2]
        c, s = math.cos(th), math.sin(th)
        disc = np.empty((K + R, 6))  # x, y, r, unit direction (robot frame) x, y, cos window
        nd = 0
        for j in range(K + R):
            if j < K:
                cx, cy, cr = circles[b, j, 0], circles[b, j, 1], circles[b, j, 2]
            elif j - K != i:
                cx, cy, cr = pose[b, j - K, 0], pose[b, j - K, 1], robot_radius
            else:
                continue
            dx, dy = cx - x, cy - y
            d2 = dx * dx + dy * dy
            if d2 >= (reach + cr) ** 2:
                continue
            dist = math.sqrt(d2)
            disc[nd, 0], disc[nd, 1], disc[nd, 2] = cx, cy, cr
            s1 = (cr + mount) / dist if dist > 0.0 else 1.0
            c1 = math.sqrt(max(0.0, 1.0 - s1 * s1))
            if dist > (cr + mount) * 1.4142135623730951 + mount and s1 * ch + c1 * sh > 0.0:
                # rays from within `mount` of the centre reach the disc only inside
                # asin((r + mount) / dist) of its bearing, widened by the cone's half-width
                # (a window under π: the sine of the sum above is positive)
                disc[nd, 3] = (c * dx + s * dy) / dist
                disc[nd, 4] = (-s * dx + c * dy) / dist
                disc[nd, 5] = c1 * ch - s1 * sh
            else:
                disc[nd, 3], disc[nd, 4], disc[nd, 5] = 1.0, 0.0, -2.0  # always tested
            nd += 1
        segw = np.empty((S, 4))  # index, bisector direction (robot frame) x, y, cos window
        ns = 0
        for k in range(S):
            fx, fy = _from_segment(x, y, segments, k)
            dmin = math.sqrt(fx * fx + fy * fy)
            if dmin >= reach:
                continue
            segw[ns, 0] = k
            segw[ns, 1], segw[ns, 2], segw[ns, 3] = 1.0, 0.0, -2.0  # always tested
            if dmin > 2.0 * mount:
                # the wall spans the angle between its end points seen from the centre;
                # a sonar within `mount` of the centre sees it at most asin(mount / dmin)
                # off that span, plus the cone's half-width
                ax, ay = segments[k, 0] - x, segments[k, 1] - y
                bx, by = segments[k, 2] - x, segments[k, 3] - y
                na, nb_ = math.sqrt(ax * ax + ay * ay), math.sqrt(bx * bx + by * by)
                ax, ay, bx, by = ax / na, ay / na, bx / nb_, by / nb_
                mx, my = ax + bx, ay + by
                cos_h = 0.5 * math.sqrt(mx * mx + my * my)  # half the span: cos, sin
                sin_h = 0.5 * math.sqrt((ax - bx) ** 2 + (ay - by) ** 2)
                sw = mount / dmin
                cw = math.sqrt(1.0 - sw * sw)
                cos_w, sin_w = cw * ch - sw * sh, sw * ch + cw * sh  # widen + half cone
                cos_tot = cos_h * cos_w - sin_h * sin_w
                if cos_h > 1e-9 and cos_h * sin_w + sin_h * cos_w > 0.0:  # total < π
                    nm = 2.0 * cos_h
                    segw[ns, 1] = (c * mx + s * my) / nm
                    segw[ns, 2] = (-s * mx + c * my) / nm
                    segw[ns, 3] = cos_tot
            ns += 1
        ssel = np.empty(ns, np.int64)
        sel = np.empty(nd, np.int64)
        for k in range(C):
            nsel = 0
            for q in range(nd):
                if cone_c[k] * disc[q, 3] + cone_s[k] * disc[q, 4] >= disc[q, 5]:
                    sel[nsel] = q
                    nsel += 1
            nss = 0
            for q in range(ns):
                if cone_c[k] * segw[q, 1] + cone_s[k] * segw[q, 2] >= segw[q, 3]:
                    ssel[nss] = int(segw[q, 0])
                    nss += 1
            best = max_range
            if nsel == 0 and nss == 0:
                out[b, i, k] = best
                continue
            for m in range(k * P, (k + 1) * P):
                ox = x + c * ray_xy[m, 0] - s * ray_xy[m, 1]
                oy = y + s * ray_xy[m, 0] + c * ray_xy[m, 1]
                ux = c * ca[m] - s * sa[m]
                uy = s * ca[m] + c * sa[m]
                for t in range(nsel):
                    q = sel[t]
                    d = _ray_circle(ox, oy, ux, uy, disc[q, 0], disc[q, 1], disc[q, 2])
                    if d < best:
                        best = d
                for t in range(nss):
                    q = ssel[t]
                    d = _ray_segment(
                        ox,
                        oy,
                        ux,
                        uy,
                        segments[q, 0],
                        segments[q, 1],
                        segments[q, 2],
                        segments[q, 3],
                    )
                    if d < best:
                        best = d
            out[b, i, k] = best


def _leader_occluded(pose: NDArray, leader_index: NDArray, segments: NDArray, out: NDArray) -> None:
    """Whether a wall cuts the line of sight from each follower to its leader.

    Args:
        pose: Robot poses, shape (B, R, 3); robots 1..R-1 are the followers.
        leader_index: Robot index of each follower's leader, shape (R - 1,).
        segments: Walls, shape (S, 4) [m].
        out: Written with the flags, shape (B, R - 1), bool.
    """
    B, R = pose.shape[0], pose.shape[1]
    N = R - 1
    S = segments.shape[0]
    for flat in nb.prange(B * N):
        b = flat // N
        k = flat % N
        fx, fy = pose[b, k + 1, 0], pose[b, k + 1, 1]
        li = leader_index[k]
        lx, ly = pose[b, li, 0], pose[b, li, 1]
        hit = False
        for q in range(S):
            if _crosses(
                fx, fy, lx, ly, segments[q, 0], segments[q, 1], segments[q, 2], segments[q, 3]
            ):
                hit = True
                break
        out[b, k] = hit


@nb.njit(cache=True)
def _resolve_world(
    pose: NDArray,
    b: int,
    prev: NDArray,
    circles: NDArray,
    segments: NDArray,
    radius: float,
    iterations: int,
    contact: NDArray,
) -> None:
    """Push the robots (discs) of world b out of obstacles, walls and each other, in place.

    Each pass moves a penetrating robot along the contact normal to touching distance
    (shared half-and-half between two robots). A robot still penetrating after the
    passes (jammed between others and a wall) goes back to its previous, penetration-
    free position, as does anything it then overlaps: no robot ever ends a step inside
    another body. The push along the normal is right only for a small move: a robot
    that starts clear of a wall cannot cross it while it moves less than its radius,
    which :func:`move` ensures by sub-stepping.

    Args:
        pose: Robot poses, shape (B, R, 3); world b's positions corrected in place.
        b: The world.
        prev: World b's poses before the move (penetration-free), shape (R, ≥2).
        circles: Obstacles per world, shape (B, K, 3) [m].
        segments: Walls, shape (S, 4) [m].
        radius: Robot collision radius [m].
        iterations: Resolution passes.
        contact: Set True where a robot penetrated anything, shape (B, R).
    """
    R = pose.shape[1]
    K = circles.shape[1]
    S = segments.shape[0]
    for _ in range(iterations):
        moved = False
        for i in range(R):
            for j in range(i + 1, R):
                dx = pose[b, i, 0] - pose[b, j, 0]
                dy = pose[b, i, 1] - pose[b, j, 1]
                d = math.sqrt(dx * dx + dy * dy)
                gap = 2.0 * radius - d
                if gap > 1e-9:
                    if d < _EPS:
                        nx, ny = 1.0, 0.0
                    else:
                        nx, ny = dx / d, dy / d
                    pose[b, i, 0] += 0.5 * gap * nx
                    pose[b, i, 1] += 0.5 * gap * ny
                    pose[b, j, 0] -= 0.5 * gap * nx
                    pose[b, j, 1] -= 0.5 * gap * ny
                    contact[b, i] = True
                    contact[b, j] = True
                    moved = True
        for i in range(R):
            for k in range(K):
                dx = pose[b, i, 0] - circles[b, k, 0]
                dy = pose[b, i, 1] - circles[b, k, 1]
                d = math.sqrt(dx * dx + dy * dy)
                gap = radius + circles[b, k, 2] - d
                if gap > 1e-9:
                    if d < _EPS:
                        nx, ny = 1.0, 0.0
                    else:
                        nx, ny = dx / d, dy / d
                    pose[b, i, 0] += gap * nx
                    pose[b, i, 1] += gap * ny
                    contact[b, i] = True
                    moved = True
            for k in range(S):
                dx, dy = _from_segment(pose[b, i, 0], pose[b, i, 1], segments, k)
                d = math.sqrt(dx * dx + dy * dy)
                gap = radius - d
                if gap > 1e-9:
                    if d < _EPS:
                        # on the wall: push to its left side
                        nx = segments[k, 1] - segments[k, 3]
                        ny = segments[k, 2] - segments[k, 0]
                        nn = math.sqrt(nx * nx + ny * ny)
                        nx, ny = nx / nn, ny / nn
                    else:
                        nx, ny = dx / d, dy / d
                    pose[b, i, 0] += gap * nx
                    pose[b, i, 1] += gap * ny
                    contact[b, i] = True
                    moved = True
        if not moved:
            break
    _fall_back(pose, b, prev, circles, segments, radius)


@nb.njit(cache=True)
def _fall_back(
    pose: NDArray, b: int, prev: NDArray, circles: NDArray, segments: NDArray, radius: float
) -> None:
    """Jammed robots of world b go back to ``prev`` (penetration-free), then whatever they hit."""
    R = pose.shape[1]
    for _ in range(R + 1):
        stuck = False
        for i in range(R):
            if _penetrates(pose, b, i, circles, segments, radius):
                pose[b, i, 0], pose[b, i, 1] = prev[i, 0], prev[i, 1]
                stuck = True
        if not stuck:
            break


@nb.njit(cache=True)
def _penetrates(
    pose: NDArray, b: int, i: int, circles: NDArray, segments: NDArray, radius: float
) -> bool:
    """Whether robot i of world b overlaps anything by more than 1e-6 m."""
    tol = 1e-6
    px, py = pose[b, i, 0], pose[b, i, 1]
    for j in range(pose.shape[1]):
        if (
            j != i
            and (pose[b, j, 0] - px) ** 2 + (pose[b, j, 1] - py) ** 2 < (2 * radius - tol) ** 2
        ):
            return True
    for k in range(circles.shape[1]):
        rr = radius + circles[b, k, 2] - tol
        if (circles[b, k, 0] - px) ** 2 + (circles[b, k, 1] - py) ** 2 < rr * rr:
            return True
    for k in range(segments.shape[0]):
        dx, dy = _from_segment(px, py, segments, k)
        if dx * dx + dy * dy < (radius - tol) ** 2:
            return True
    return False


@nb.njit(cache=True)
def _path_blocked(
    ax: float, ay: float, bx: float, by: float, b: int, circles: NDArray, segments: NDArray
) -> bool:
    """Whether the straight path of a robot's centre from A to B touches a wall or a circle.

    A wall is hit when the path crosses or touches the segment (closer than 1e-9 m);
    a circle when the path enters its disc. The robot's own radius is not added: this
    is the test that the centre stayed on its side of every wall.
    """
    tol = 1e-9
    for k in range(segments.shape[0]):
        x1, y1, x2, y2 = segments[k, 0], segments[k, 1], segments[k, 2], segments[k, 3]
        ex, ey = x2 - x1, y2 - y1
        ll = math.sqrt(ex * ex + ey * ey)
        sa = ex * (ay - y1) - ey * (ax - x1)  # signed distance × ll of A, B to the wall line
        sb = ex * (by - y1) - ey * (bx - x1)
        if (sa > tol * ll and sb > tol * ll) or (sa < -tol * ll and sb < -tol * ll):
            continue  # both ends strictly on one side
        fx, fy = bx - ax, by - ay
        sc = fx * (y1 - ay) - fy * (x1 - ax)  # the wall's ends against the path's line
        sd = fx * (y2 - ay) - fy * (x2 - ax)
        if ((sa > 0.0) != (sb > 0.0)) and ((sc > 0.0) != (sd > 0.0)):
            return True  # proper crossing
        t2 = tol * tol
        if (
            point_segment_sq(ax, ay, x1, y1, x2, y2) < t2
            or point_segment_sq(bx, by, x1, y1, x2, y2) < t2
            or point_segment_sq(x1, y1, ax, ay, bx, by) < t2
            or point_segment_sq(x2, y2, ax, ay, bx, by) < t2
        ):
            return True
    for k in range(circles.shape[1]):
        cr = circles[b, k, 2]
        if point_segment_sq(circles[b, k, 0], circles[b, k, 1], ax, ay, bx, by) < cr * cr:
            return True
    return False


#: A sub-step moves a robot's centre at most this fraction of its radius (see :func:`move`).
SUBSTEP_FRACTION = 0.5
#: Most sub-steps of one control period; the config validator keeps a period within them.
MAX_SUBSTEPS = 64


def _move(
    pose: NDArray,
    vel: NDArray,
    acc: NDArray,
    cmd: NDArray,
    slip: NDArray,
    limits: NDArray,
    slip_std: NDArray,
    dt: float,
    circles: NDArray,
    segments: NDArray,
    radius: float,
    iterations: int,
    contact: NDArray,
) -> None:
    """One control period of every robot, collisions resolved.

    Per robot: command → curvature-keeping scaling (thesis Sec. 3.1.1) → acceleration
    limits (the applied velocity) → wheel slip noise → exact arc integration (Eq. 2.1),
    with the scalar laws of :mod:`formation_env.kinematics`; then the collisions are
    resolved (:func:`_resolve_world`).

    Continuous collision: a world whose fastest robot would travel more than
    ``SUBSTEP_FRACTION × radius`` along its arc in ``dt`` is advanced in n equal
    sub-steps of the same arcs (n ≤ :data:`MAX_SUBSTEPS`), resolving after each, so no
    robot moves further than half its radius between two resolutions and none can pass
    through a wall or a circle (the config keeps a period at ``v_max`` plus 4 σ of slip
    within the sub-steps; a rarer slip is still caught by the swept test below). At the
    default period and speeds n = 1: one arc and one resolution, as without
    sub-stepping. After each sub-step, a swept test: a robot
    whose straight path from its pose at the start of the period crosses a wall or
    enters a circle stops where the sub-step began for the rest of the period (a
    collision), and so does whatever it then overlaps. So the segment between two
    consecutive poses of a robot never crosses a wall, even where a long, fast arc
    would round a wall's end within one period.

    Args:
        pose: Poses, shape (B, R, 3), advanced in place.
        vel: Applied (v, ω), shape (B, R, 2), updated in place.
        acc: Written with the applied (a, α), shape (B, R, 2).
        cmd: Commanded (v, ω), shape (B, R, 2) [m/s, rad/s].
        slip: Standard-normal slip draws, shape (B, R, 2).
        limits: ``[v_max, ω_max, a_max, α_max]``.
        slip_std: Slip std ``[σ_v, σ_ω]``.
        dt: Step length [s].
        circles: Obstacles per world, shape (B, K, 3) [m].
        segments: Walls, shape (S, 4) [m].
        radius: Robot collision radius [m].
        iterations: Resolution passes per (sub-)step.
        contact: Written True where a robot collided this period, shape (B, R).
    """
    B, R = pose.shape[0], pose.shape[1]
    reach = SUBSTEP_FRACTION * radius
    for b in nb.prange(B):
        start = np.empty((R, 2))
        prev = np.empty((R, 2))
        ve = np.empty(R)
        we = np.empty(R)
        n = 1
        for i in range(R):
            contact[b, i] = False
            start[i, 0], start[i, 1] = pose[b, i, 0], pose[b, i, 1]
            vc, wc = scale_command(cmd[b, i, 0], cmd[b, i, 1], limits[0], limits[1])
            v0, w0 = vel[b, i, 0], vel[b, i, 1]
            v, w = limit_step(v0, w0, vc, wc, limits[2], limits[3], dt)
            vel[b, i, 0], vel[b, i, 1] = v, w
            acc[b, i, 0], acc[b, i, 1] = (v - v0) / dt, (w - w0) / dt
            ve[i] = v + slip_std[0] * slip[b, i, 0]
            we[i] = w + slip_std[1] * slip[b, i, 1]
            travel = abs(ve[i]) * dt  # arc length of the centre's path [m]
            if travel > reach:
                n = max(n, min(MAX_SUBSTEPS, math.ceil(travel / reach)))
        h = dt / n
        stopped = np.zeros(R, np.bool_)
        for _ in range(n):
            for i in range(R):
                prev[i, 0], prev[i, 1] = pose[b, i, 0], pose[b, i, 1]
                if not stopped[i]:
                    pose[b, i, 0], pose[b, i, 1], pose[b, i, 2] = arc_step(
                        pose[b, i, 0], pose[b, i, 1], pose[b, i, 2], ve[i], we[i], h
                    )
            _resolve_world(pose, b, prev, circles, segments, radius, iterations, contact)
            _stop_blocked(pose, b, start, prev, circles, segments, radius, contact, stopped)


@nb.njit(cache=True)
def _stop_blocked(
    pose: NDArray,
    b: int,
    start: NDArray,
    prev: NDArray,
    circles: NDArray,
    segments: NDArray,
    radius: float,
    contact: NDArray,
    stopped: NDArray,
) -> None:
    """Swept test of world b: a robot whose straight path from its period's ``start``
    crosses a wall or enters a circle stops at ``prev`` (a collision), as does whatever
    it then overlaps."""
    hit = False
    for i in range(pose.shape[1]):
        if _path_blocked(
            start[i, 0], start[i, 1], pose[b, i, 0], pose[b, i, 1], b, circles, segments
        ):
            pose[b, i, 0], pose[b, i, 1] = prev[i, 0], prev[i, 1]
            contact[b, i] = True
            stopped[i] = True
            hit = True
    if hit:
        _fall_back(pose, b, prev, circles, segments, radius)


def sonar_rays(
    mount: NDArray, cone_width: float, rays_per_cone: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ray origins and headings of the sonar cones, cone-major.

    Args:
        mount: Sonar mounting ``[x, y, heading]``, shape (C, 3) [m, m, rad].
        cone_width: Full cone width [rad].
        rays_per_cone: Rays sampling each cone (evenly over its width).

    Returns:
        ``(ray_xy (C·P, 2), ray_angle (C·P,))``.
    """
    if rays_per_cone == 1:
        offsets = np.zeros(1)
    else:
        offsets = np.linspace(-cone_width / 2, cone_width / 2, rays_per_cone)
    ray_xy = np.repeat(mount[:, :2], rays_per_cone, axis=0)
    ray_angle = (mount[:, 2:3] + offsets[None, :]).reshape(-1)
    return np.ascontiguousarray(ray_xy), np.ascontiguousarray(ray_angle)


def _write_observations(
    ids: NDArray,
    pose: NDArray,
    vel: NDArray,
    sonar: NDArray,
    occluded: NDArray,
    leader_index: NDArray,
    slots: NDArray,
    goal: NDArray,
    received: NDArray,
    noise: NDArray,
    noise_at: NDArray,
    std: NDArray,
    layout: NDArray,
    first_agent: int,
    min_range: float,
    max_range: float,
    obs: NDArray,
) -> None:
    """Noisy observations of every agent of the worlds ``ids`` (thesis Sec. 3.1.1, Eq. 4.2).

    Args:
        ids: World indices to write, shape (k,).
        pose, vel: True poses (B, R, 3) and applied velocities (B, R, 2).
        sonar: True sonar ranges, shape (B, R, C) [m].
        occluded: Wall between follower and leader, shape (B, N).
        leader_index: Robot index of each follower's leader, shape (N,).
        slots: Desired slots, shape (N, 3).
        goal: Goal ``[x, y, valid]``, shape (3,).
        received: Received leader states (communicated), shape (B, N, 7).
        noise: Standard-normal draws of the worlds ``ids``, shape (k, Cn).
        noise_at: Offsets of the sonar, measurement and pose noise in a noise row (3,).
        std: ``[sonar, sonar_rel, range, bearing, orientation, pose_xy, pose_theta]``.
        layout: Offsets of sonar, leader_measurement, leader_visible, pose, velocity,
            slot, goal, leader_state (−1: absent) in an observation row (8,).
        first_agent: 0 when the leader is an agent, else 1.
        min_range, max_range: Sonar range [m]; also the leader's visibility range.
        obs: Written rows, shape (B, A, D) float32.
    """
    R = pose.shape[1]
    C = sonar.shape[2]
    D = obs.shape[2]
    so, mo, po = noise_at[0], noise_at[1], noise_at[2]
    for q in nb.prange(ids.shape[0]):
        b = ids[q]
        for i in range(first_agent, R):
            a = i - first_agent
            row = obs[b, a]
            for j in range(D):
                row[j] = 0.0
            for c in range(C):
                s = sonar[b, i, c]
                if s < max_range:  # no echo reads max_range exactly
                    s += (std[0] + std[1] * s) * noise[q, so + i * C + c]
                    s = min(max(s, min_range), max_range)
                row[layout[0] + c] = s
            mx = pose[b, i, 0] + std[5] * noise[q, po + 3 * i]
            my = pose[b, i, 1] + std[5] * noise[q, po + 3 * i + 1]
            mt = wrap_scalar(pose[b, i, 2] + std[6] * noise[q, po + 3 * i + 2])
            row[layout[3]], row[layout[3] + 1], row[layout[3] + 2] = mx, my, mt
            row[layout[4]], row[layout[4] + 1] = vel[b, i, 0], vel[b, i, 1]
            if goal[2] > 0.0:
                gx, gy = goal[0] - mx, goal[1] - my
                row[layout[6]] = math.sqrt(gx * gx + gy * gy)
                row[layout[6] + 1] = wrap_scalar(math.atan2(gy, gx) - mt)
            if i == 0:
                continue
            k = i - 1
            li = leader_index[k]
            dx = pose[b, li, 0] - pose[b, i, 0]
            dy = pose[b, li, 1] - pose[b, i, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d <= max_range and not occluded[b, k]:
                m = layout[1]
                row[m] = max(d + std[2] * noise[q, mo + 3 * k], 0.0)
                row[m + 1] = wrap_scalar(
                    math.atan2(dy, dx) - pose[b, i, 2] + std[3] * noise[q, mo + 3 * k + 1]
                )
                row[m + 2] = wrap_scalar(
                    pose[b, li, 2] - pose[b, i, 2] + std[4] * noise[q, mo + 3 * k + 2]
                )
                row[layout[2]] = 1.0
            for j in range(3):
                row[layout[5] + j] = slots[k, j]
            if layout[7] >= 0:
                for j in range(7):
                    row[layout[7] + j] = received[b, k, j]


def _dispatch(py_func):
    """Compile one kernel twice, serial and thread-parallel; pick by batch size.

    One source, two compilations: ``prange`` is a plain ``range`` in the serial one.
    The first positional array whose leading axes are (B, R) decides.
    """
    serial, parallel = serial_and_parallel(py_func)

    def kernel(*args):
        pose = next(a for a in args if isinstance(a, np.ndarray) and a.ndim == 3)
        big = pose.shape[0] * pose.shape[1] >= PARALLEL_MIN_ROBOTS
        return (parallel if big else serial)(*args)

    kernel.__doc__ = py_func.__doc__
    kernel.__name__ = py_func.__name__.lstrip("_")
    kernel.serial, kernel.parallel = serial, parallel
    return kernel


move = _dispatch(_move)
cast_sonar = _dispatch(_cast_sonar)
leader_occluded = _dispatch(_leader_occluded)
write_observations = _dispatch(_write_observations)


def compiled(n_robots: int) -> SimpleNamespace:
    """The kernels compiled for a batch of ``n_robots`` robots (B·R), chosen once.

    The simulator picks serial or parallel at construction instead of per call, which
    saves the dispatcher's few microseconds on every call of a single env's step.
    """
    kind = "parallel" if n_robots >= PARALLEL_MIN_ROBOTS else "serial"
    kernels = (move, cast_sonar, leader_occluded, write_observations)
    return SimpleNamespace(**{k.__name__: getattr(k, kind) for k in kernels})
