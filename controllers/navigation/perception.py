"""Perception for the DES experts: sonar echoes → obstacle and wall percepts.

The 16 sonars (thesis Sec. 3.1.1, :data:`formation_env.robot.P3AT_SONARS`) give one
range per cone. A reading below ``max_range`` is an echo at the cone's axis::

    hit_i = p + R(θ) m_i + r_i (cos(θ + h_i), sin(θ + h_i))

with mount m_i and heading h_i. From the hits:

* **obstacle** (the nearest echo in the sector the robot drives toward): with ≥ 3
  neighbouring echoes a Kåsa circle fit, else a circle of ``default_radius`` behind the
  echo along the ray. Where the ray meets the surface along its normal, that circle
  contains every smaller one tangent there, so an over-estimated radius is the safe
  side; an oblique echo shifts the centre sideways, which the avoidance margin must
  absorb. Neighbours on a straight line are a wall's *contact point* (radius 0): a wall
  straight ahead is handled as an obstacle (Sec. 5.2.2). ``geometry="map"`` (a
  privileged ablation, named as such) snaps the echo to the map: the circle it lies
  on, a wall's contact point, or else another robot.
* **wall** (at a side): the two 90° sonars of that side and the 50° one, fitted with a
  line (PCA); a wall when both 90° sonars echo at similar ranges and the fit's
  residual is below ``line_tol``. With ``geometry="map"`` the nearest wall segment.

Echoes flagged ``skip`` (those on the robot's leader or on team mates, whose
positions the expert knows) take part in neither.

Every function here is compiled with numba: :func:`perceive` runs the percepts of a
whole batch of robots (every follower of every world) in one call, and the single-robot
forms :func:`perceive_obstacle` / :func:`perceive_wall` call the same scalar code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.state import check_positive
from formation_env.jit import CONTROLLER_PARALLEL_MIN, serial_and_parallel
from formation_env.robot import P3AT_SONARS

__all__ = [
    "GEOMETRY",
    "KIND_CIRCLE",
    "KIND_CONTACT",
    "KIND_NONE",
    "Obstacle",
    "PerceptionConfig",
    "Wall",
    "fit_circle",
    "fit_line",
    "mates_in_way",
    "perceive",
    "perceive_obstacle",
    "perceive_wall",
    "robot_echoes",
    "segment_distance_to",
    "sonar_hits",
    "track_wall",
]

GEOMETRY = ("sonar", "map")
#: Obstacle kinds in :func:`perceive`'s output.
KIND_NONE, KIND_CIRCLE, KIND_CONTACT, KIND_ROBOT = 0, 1, 2, 3
_KIND_NAMES = ("none", "circle", "contact", "robot")
_LEFT = np.array([15, 0, 1], dtype=np.int64)  # 90° rear-left, 90° front-left, 50° left
_RIGHT = np.array([8, 7, 6], dtype=np.int64)
_MOUNT = np.ascontiguousarray(P3AT_SONARS)
_SNAP = 0.15  # map mode: an echo within this of a map body lies on it [m]
#: How far each sonar's axis is off the direction of travel: forward (row 0), backward
#: (row 1) [rad].
_OFF_TRAVEL = np.array(
    [[abs(math.atan2(math.sin(a), math.cos(a))) for a in (h, h - math.pi)] for h in _MOUNT[:, 2]]
).T.copy()


@dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """Thresholds of the sonar events and of the geometry fits.

    Attributes:
        obstacle_range: An echo ahead nearer than this signals an obstacle (β1) [m].
        wall_range: Side echoes nearer than this signal a wall (β2) [m].
        release_margin: Free space (β3) once readings exceed the thresholds by this [m].
        release_angle: While avoiding, the "ahead" sector is this much wider [rad].
        release_after: Free space (β3) once free for this long [s].
        ahead_angle: Sonars whose axis is within this of the direction of travel look
            "ahead" [rad].
        cluster_gap: Neighbouring echoes closer than this belong to one body [m].
        default_radius: Radius assumed for an obstacle seen by fewer than 3 sonars [m].
        max_radius: A fitted circle larger than this is not an obstacle [m].
        line_tol: RMS residual below which echoes lie on a line (a wall) [m].
        parallel_tol: The two 90° sonars of a side differ by less than this along a
            wall [m].
        lost_after: The leader unseen this long fires "leader lost" (γ1) [s].
        max_range: Sonar range meaning "no echo" [m].
        geometry: ``"sonar"`` (fitted from echoes) or ``"map"`` (map-aided ablation).
    """

    obstacle_range: float = 0.8  # [m]
    wall_range: float = 0.9  # [m]
    release_margin: float = 0.3  # [m]
    release_angle: float = 0.4  # [rad]
    release_after: float = 0.5  # [s]
    ahead_angle: float = 0.9  # [rad]
    cluster_gap: float = 0.45  # [m]
    default_radius: float = 0.6  # [m]
    max_radius: float = 1.2  # [m]
    line_tol: float = 0.05  # [m]
    parallel_tol: float = 0.4  # [m]
    lost_after: float = 1.5  # [s]
    max_range: float = 7.0  # [m]
    geometry: str = "sonar"

    def __post_init__(self) -> None:
        check_positive(
            self, "obstacle_range", "wall_range", "ahead_angle", "cluster_gap",
            "default_radius", "max_radius", "line_tol", "parallel_tol", "max_range",
        )  # fmt: skip
        for name in ("release_margin", "release_angle", "release_after", "lost_after"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"PerceptionConfig.{name} must be finite and >= 0, got {value!r}")
        if self.geometry not in GEOMETRY:
            raise ValueError(
                f"PerceptionConfig.geometry must be one of {GEOMETRY}, got {self.geometry!r}"
            )

    def fit_params(self) -> NDArray[np.float64]:
        """The fit settings as the array the compiled kernels take."""
        return np.array(
            [
                self.cluster_gap,
                self.default_radius,
                self.max_radius,
                self.line_tol,
                self.parallel_tol,
                self.max_range,
                float(self.geometry == "map"),
            ]
        )


class Obstacle(NamedTuple):
    """A perceived obstacle: centre (2,) [m], radius [m], kind ('circle', 'contact', 'robot')."""

    centre: NDArray
    radius: float
    kind: str


class Wall(NamedTuple):
    """A perceived wall: a point on it (2,), unit direction (2,) along the robot's heading,
    the side it is on (+1 left, −1 right), and its distance from the robot centre [m]."""

    point: NDArray
    direction: NDArray
    side: int
    distance: float


def segment_distance_to(c: NDArray, a: NDArray, b: NDArray) -> NDArray:
    """Distance from points c to segments a→b, each its own, batched (..., 2) → (...) [m]."""
    e = b - a
    u = np.clip(np.sum((c - a) * e, -1) / np.maximum(np.sum(e * e, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + u[..., None] * e - c, axis=-1)


def mates_in_way(
    pose: NDArray, target: NDArray, mates: NDArray, mates_vel: NDArray, path_reach: float,
    diameter: float, gap: float,
) -> NDArray[np.int64]:  # fmt: skip
    """The nearest team mate closing in on each follower's straight way to its target.

    Mate j is in follower i's way when its centre lies within ``path_reach`` of the
    segment from i to its target, ahead of i along it, less than ``gap`` beyond touching
    (centre distance − ``diameter`` < ``gap``), and closing in: the relative velocity
    (each robot's ``v`` along its heading) brings it nearer at more than a tenth of its
    distance per second. One compiled pass over worlds × followers × mates.

    Args:
        pose: Followers' poses, shape (B, N, 3). target: Their targets, (B, N, 2).
        mates: Team mates' broadcast poses, shape (B, N, 3) (mate j is follower j; its
            own row gives follower i's heading), and ``mates_vel`` their (v, ω), (B, N, 2).
        path_reach: Centre distance from the segment that counts as on the way [m].
        diameter, gap: Two robots' radii and the gap that counts as close [m].

    Returns:
        The mate's index, shape (B, N), -1 for none; ties go to the lower index.
    """
    B, N = pose.shape[:2]
    out = np.empty((B, N), dtype=np.int64)
    _mates_in_way(
        np.ascontiguousarray(pose, float), np.ascontiguousarray(target, float),
        np.ascontiguousarray(mates, float), np.ascontiguousarray(mates_vel, float),
        float(path_reach), float(diameter), float(gap), out,
    )  # fmt: skip
    return out


@nb.njit(cache=True)
def _mates_in_way(
    pose: NDArray, target: NDArray, mates: NDArray, mates_vel: NDArray, path_reach: float,
    diameter: float, gap: float, out: NDArray,
) -> None:  # fmt: skip
    """:func:`mates_in_way` of every follower, written into ``out`` (B, N)."""
    B, N = pose.shape[0], pose.shape[1]
    for b in range(B):
        for i in range(N):
            px, py = pose[b, i, 0], pose[b, i, 1]
            ex, ey = target[b, i, 0] - px, target[b, i, 1] - py
            ee = max(ex * ex + ey * ey, 1e-12)
            vix = mates_vel[b, i, 0] * math.cos(mates[b, i, 2])
            viy = mates_vel[b, i, 0] * math.sin(mates[b, i, 2])
            best, pick = math.inf, -1
            for j in range(N):
                if j == i:
                    continue
                rx, ry = mates[b, j, 0] - px, mates[b, j, 1] - py
                dist = math.sqrt(rx * rx + ry * ry)
                along = rx * ex + ry * ey
                u = min(max(along / ee, 0.0), 1.0)
                qx, qy = px + u * ex - mates[b, j, 0], py + u * ey - mates[b, j, 1]
                if not math.sqrt(qx * qx + qy * qy) < path_reach:
                    continue
                if not (along > 0.0 and dist - diameter < gap):
                    continue
                vjx = mates_vel[b, j, 0] * math.cos(mates[b, j, 2])
                vjy = mates_vel[b, j, 0] * math.sin(mates[b, j, 2])
                if not ((vjx - vix) * rx + (vjy - viy) * ry < -0.1 * dist):
                    continue
                if dist < best:
                    best, pick = dist, j
            out[b, i] = pick


def sonar_hits(pose: ArrayLike, ranges: ArrayLike, max_range: float) -> tuple[NDArray, NDArray]:
    """Echo points of every sonar in the world frame.

    Args:
        pose: Robot poses [x, y, θ], shape (..., 3) [m, m, rad].
        ranges: Sonar ranges, shape (..., 16) [m].
        max_range: "No echo" range [m].

    Returns:
        ``(points (..., 16, 2), valid (..., 16))``.
    """
    p = np.asarray(pose, dtype=float)
    r = np.asarray(ranges, dtype=float)
    lead = np.broadcast_shapes(p.shape[:-1], r.shape[:-1])
    M = int(np.prod(lead))
    p = np.ascontiguousarray(np.broadcast_to(p, (*lead, 3))).reshape(M, 3)
    r = np.ascontiguousarray(np.broadcast_to(r, (*lead, 16))).reshape(M, 16)
    pts = np.empty((M, 16, 2))
    _sonar_points(p, r, pts)
    return pts.reshape(*lead, 16, 2), (r < max_range - 1e-6).reshape(*lead, 16)


@nb.njit(cache=True)
def _hits(x: float, y: float, th: float, ranges: NDArray, out: NDArray) -> None:
    """One robot's echo points (:func:`sonar_hits`) written into ``out`` (16, 2)."""
    c, s = math.cos(th), math.sin(th)
    for i in range(16):
        r = ranges[i]
        mx, my, mh = _MOUNT[i, 0], _MOUNT[i, 1], _MOUNT[i, 2]
        out[i, 0] = x + c * mx - s * my + r * math.cos(th + mh)
        out[i, 1] = y + s * mx + c * my + r * math.sin(th + mh)


@nb.njit(cache=True)
def _sonar_points(pose: NDArray, ranges: NDArray, out: NDArray) -> None:
    """:func:`sonar_hits` of M robots: poses (M, 3), ranges (M, 16) → out (M, 16, 2)."""
    for m in range(pose.shape[0]):
        _hits(pose[m, 0], pose[m, 1], pose[m, 2], ranges[m], out[m])


#: A robot's outline for the governor: 8 points on its circle (unit radius).
_RING = np.stack([np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)], -1)


def robot_echoes(
    pose: NDArray, ranges: NDArray, max_range: float, leader: NDArray, leader_vel: NDArray,
    leader_known: NDArray, mates: NDArray, mates_vel: NDArray, radius: float,
    leader_margin: float, team_margin: float, a_max: float = math.inf, dt: float = 0.0,
) -> tuple[NDArray, tuple[NDArray, NDArray, NDArray, NDArray]]:  # fmt: skip
    """Echoes on the leader and on team mates, whose positions a follower knows.

    An echo within ``radius + leader_margin`` of the leader's (tracked) position, or
    ``radius + team_margin`` of a team mate's (broadcast) one, lies on that robot
    (:func:`sonar_hits` gives the echoes). Those are skipped by perception and not
    remembered by the governor; it gets them, and each known robot's outline (8 points
    on its circle: they count in the blind sectors between the cones too), as moving
    echoes credited with the speed along the follower's heading of the robot each
    lies on (the nearest robot whose margin it is within). With a finite ``a_max`` each
    known robot's outline also counts where that robot would stop if it braked now,
    ``u²/(2 a_max) + |u| dt`` on along its heading, less the part of that travel along
    the follower's own heading away from it (the credit stands for that): a team mate
    crossing the follower's way is in its way before it gets there.

    Args:
        pose: Followers' measured poses, shape (B, N, 3). ranges: Their sonar ranges,
            shape (B, N, 16) [m].
        max_range: "No echo" range [m].
        leader: Each follower's leader pose, shape (B, N, 3); ``leader_vel`` its
            (v, ω), shape (B, N, 2); ``leader_known`` whether its outline counts, (B, N).
        mates: Team mates' poses, shape (B, K, 3) (K = N, or 0 for none), and
            ``mates_vel`` their (v, ω), shape (B, K, 2). A follower is not its own mate.
        radius: Robot radius [m].
        leader_margin, team_margin: The margins [m].
        a_max, dt: Braking deceleration [m/s²] and control period [s] of the known
            robots (``a_max = inf``: no stopping outlines).

    Returns:
        ``(skip (B, N, 16), (points (B, N, Q, 2), uncertainty, valid, credit (B, N, Q)))``
        with Q = 16 + 16 (1 + K) (each known robot's outline now, then where it would
        stop): :meth:`~controllers.navigation.safety.EchoMemory.govern`'s ``moving``
        echoes.
    """
    B, N = pose.shape[:2]
    K = mates.shape[1]
    Q = 16 + 16 * (1 + K)
    skip = np.empty((B, N, 16), dtype=bool)
    pts = np.empty((B, N, Q, 2))
    valid = np.empty((B, N, Q), dtype=bool)
    credit = np.empty((B, N, Q))
    _robot_echoes(
        np.ascontiguousarray(pose, float), np.ascontiguousarray(ranges, float),
        max_range - 1e-6, np.ascontiguousarray(leader, float),
        np.ascontiguousarray(leader_vel, float), np.ascontiguousarray(leader_known, bool),
        np.ascontiguousarray(mates, float), np.ascontiguousarray(mates_vel, float),
        radius, radius + leader_margin, radius + team_margin, float(a_max), float(dt), skip,
        pts, valid, credit,
    )  # fmt: skip
    return skip, (pts, np.zeros((B, N, Q)), valid, credit)


@nb.njit(cache=True)
def _robot_echoes(
    pose: NDArray, ranges: NDArray, no_echo: float, leader: NDArray, leader_vel: NDArray,
    leader_known: NDArray, mates: NDArray, mates_vel: NDArray, radius: float,
    leader_reach: float, mate_reach: float, a_max: float, dt: float, skip: NDArray,
    pts: NDArray, valid: NDArray, credit: NDArray,
) -> None:  # fmt: skip
    """:func:`robot_echoes` of every follower, written into skip, pts, valid, credit."""
    B, N, K = pose.shape[0], pose.shape[1], mates.shape[1]
    J = 1 + K
    bx, by = np.empty(J), np.empty(J)  # the known bodies: the leader, then the mates
    reach = np.empty(J)
    along = np.empty(J)
    sx, sy = np.empty(J), np.empty(J)  # where each would stop, from where it is
    for b in range(B):
        for n in range(N):
            x, y, th = pose[b, n, 0], pose[b, n, 1], pose[b, n, 2]
            c, s = math.cos(th), math.sin(th)
            lth = leader[b, n, 2]
            bx[0], by[0], reach[0] = leader[b, n, 0], leader[b, n, 1], leader_reach
            u = leader_vel[b, n, 0]
            along[0] = u * math.cos(lth) * c + u * math.sin(lth) * s
            _stop_shift(u, lth, c, s, a_max, dt, sx, sy, 0)
            for j in range(K):
                mth = mates[b, j, 2]
                bx[1 + j], by[1 + j] = mates[b, j, 0], mates[b, j, 1]
                reach[1 + j] = -1.0 if j == n else mate_reach
                u = mates_vel[b, j, 0]
                along[1 + j] = u * math.cos(mth) * c + u * math.sin(mth) * s
                _stop_shift(u, mth, c, s, a_max, dt, sx, sy, 1 + j)
            _hits(x, y, th, ranges[b, n], pts[b, n])
            for i in range(16):
                r = ranges[b, n, i]
                hx, hy = pts[b, n, i, 0], pts[b, n, i, 1]
                near, best = 0, math.inf
                for j in range(J):
                    d = math.sqrt((hx - bx[j]) ** 2 + (hy - by[j]) ** 2)
                    if d < reach[j] and d < best:
                        near, best = j, d
                skip[b, n, i] = r < no_echo and best < math.inf
                valid[b, n, i] = skip[b, n, i]
                credit[b, n, i] = along[near]
            for j in range(J):
                known = leader_known[b, n] if j == 0 else j - 1 != n
                moves = sx[j] * sx[j] + sy[j] * sy[j] > 1e-6
                for k in range(8):
                    q = 16 + 16 * j + k
                    pts[b, n, q, 0] = bx[j] + radius * _RING[k, 0]
                    pts[b, n, q, 1] = by[j] + radius * _RING[k, 1]
                    valid[b, n, q] = known
                    credit[b, n, q] = along[j]
                    pts[b, n, q + 8, 0] = pts[b, n, q, 0] + sx[j]
                    pts[b, n, q + 8, 1] = pts[b, n, q, 1] + sy[j]
                    valid[b, n, q + 8] = known and moves
                    credit[b, n, q + 8] = along[j]


@nb.njit(cache=True)
def _stop_shift(
    u: float, heading: float, c: float, s: float, a_max: float, dt: float, sx: NDArray,
    sy: NDArray, j: int,
) -> None:  # fmt: skip
    """Where a robot at speed u and ``heading`` stops if it brakes now, from where it is,
    less the part along the follower's heading (c, s) away from it; into sx[j], sy[j]."""
    d = u * u / (2.0 * a_max) + abs(u) * dt if a_max < math.inf else 0.0
    d = d if u >= 0.0 else -d
    x, y = d * math.cos(heading), d * math.sin(heading)
    par = x * c + y * s
    if par > 0.0:
        x, y = x - par * c, y - par * s
    sx[j], sy[j] = x, y


# ---------------------------------------------------------------------- compiled core
@nb.njit(cache=True)
def _kasa(px: NDArray, py: NDArray, n: int) -> tuple[float, float, float, float]:
    """Kåsa circle fit of n points: ``(cx, cy, r, rms)``; r = −1 when degenerate."""
    mx, my = 0.0, 0.0
    for i in range(n):
        mx += px[i]
        my += py[i]
    mx /= n
    my /= n
    suu = suv = svv = suuu = svvv = suvv = svuu = 0.0
    for i in range(n):
        u, v = px[i] - mx, py[i] - my
        suu += u * u
        suv += u * v
        svv += v * v
        suuu += u * u * u
        svvv += v * v * v
        suvv += u * v * v
        svuu += v * u * u
    det = suu * svv - suv * suv
    if abs(det) < 1e-12:
        return mx, my, -1.0, np.inf
    bu = 0.5 * (suuu + suvv)
    bv = 0.5 * (svvv + svuu)
    uc = (bu * svv - bv * suv) / det
    vc = (suu * bv - suv * bu) / det
    r = math.sqrt(uc * uc + vc * vc + (suu + svv) / n)
    cx, cy = uc + mx, vc + my
    rms = 0.0
    for i in range(n):
        e = math.sqrt((px[i] - cx) ** 2 + (py[i] - cy) ** 2) - r
        rms += e * e
    return cx, cy, r, math.sqrt(rms / n)


@nb.njit(cache=True)
def _pca_line(px: NDArray, py: NDArray, n: int) -> tuple[float, float, float, float, float]:
    """Total-least-squares line of n points: ``(mx, my, dx, dy, rms)``."""
    mx, my = 0.0, 0.0
    for i in range(n):
        mx += px[i]
        my += py[i]
    mx /= n
    my /= n
    sxx = sxy = syy = 0.0
    for i in range(n):
        u, v = px[i] - mx, py[i] - my
        sxx += u * u
        sxy += u * v
        syy += v * v
    ang = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # principal axis of the scatter
    dx, dy = math.cos(ang), math.sin(ang)
    rms = 0.0
    for i in range(n):
        e = -(px[i] - mx) * dy + (py[i] - my) * dx
        rms += e * e
    return mx, my, dx, dy, math.sqrt(rms / n)


@nb.njit(cache=True)
def _nearest_segment(qx: float, qy: float, seg: NDArray) -> tuple[int, float, float, float]:
    """The wall segment nearest to q: ``(index, distance, foot x, foot y)`` (−1 if none)."""
    best, bj, fx, fy = np.inf, -1, qx, qy
    for j in range(seg.shape[0]):
        ax, ay = seg[j, 0], seg[j, 1]
        ex, ey = seg[j, 2] - ax, seg[j, 3] - ay
        u = ((qx - ax) * ex + (qy - ay) * ey) / max(ex * ex + ey * ey, 1e-12)
        u = min(max(u, 0.0), 1.0)
        hx, hy = ax + u * ex, ay + u * ey
        d = math.sqrt((hx - qx) ** 2 + (hy - qy) ** 2)
        if d < best:
            best, bj, fx, fy = d, j, hx, hy
    return bj, best, fx, fy


@nb.njit(cache=True)
def _obstacle(
    x: float,
    y: float,
    th: float,
    ranges: NDArray,
    skip: NDArray,
    threshold: float,
    half: float,
    travel: float,
    prm: NDArray,
    circles: NDArray,
    segments: NDArray,
    robot_radius: float,
    hits: NDArray,
    work: NDArray,
) -> tuple[int, float, float, float]:
    """The nearest obstacle in the sector of travel within ``threshold``.

    ``hits``: the echo points (:func:`_hits`), shape (16, 2); ``work``: scratch space,
    shape (2, 7).

    Returns ``(kind, cx, cy, radius)``, kind :data:`KIND_NONE` when there is none.
    """
    gap, r_default, r_max, line_tol, max_range, use_map = (
        prm[0], prm[1], prm[2], prm[3], prm[5], prm[6] > 0.5,
    )  # fmt: skip
    hx, hy = hits[:, 0], hits[:, 1]
    no_echo = max_range - 1e-6
    k, best = -1, threshold
    for i in range(16):
        r = ranges[i]
        off = _OFF_TRAVEL[0 if travel >= 0.0 else 1, i]  # from the sector it drives toward
        if r < no_echo and not skip[i] and off <= half and r < best:
            k, best = i, r
    if k < 0:
        return KIND_NONE, 0.0, 0.0, 0.0
    ux, uy = math.cos(th + _MOUNT[k, 2]), math.sin(th + _MOUNT[k, 2])
    if use_map:
        kind, rad = KIND_ROBOT, robot_radius
        cx, cy = hx[k] + robot_radius * ux, hy[k] + robot_radius * uy
        bd = np.inf
        for j in range(circles.shape[0]):
            dj = math.sqrt((circles[j, 0] - hx[k]) ** 2 + (circles[j, 1] - hy[k]) ** 2)
            dc = abs(dj - circles[j, 2])
            if dc < _SNAP and dc < bd:
                bd, kind, cx, cy, rad = dc, KIND_CIRCLE, circles[j, 0], circles[j, 1], circles[j, 2]
        if segments.shape[0] > 0:
            j, ds, fx, fy = _nearest_segment(hx[k], hy[k], segments)
            if ds < min(bd, _SNAP):
                kind, cx, cy, rad = KIND_CONTACT, fx, fy, 0.0
        return kind, cx, cy, rad
    # sonar mode: the cluster of neighbouring echoes around the nearest one
    px, py = work[0], work[1]
    px[0], py[0] = hx[k], hy[k]
    n = 1
    for step in (1, -1):
        j = k
        for _ in range(3):  # at most 3 neighbours each way
            m = (j + step) % 16
            valid = ranges[m] < no_echo and not skip[m]
            if not valid or math.sqrt((hx[m] - hx[j]) ** 2 + (hy[m] - hy[j]) ** 2) > gap:
                break
            px[n], py[n] = hx[m], hy[m]
            n += 1
            j = m
    if n >= 3:
        cx, cy, rad, rms = _kasa(px, py, n)
        _, _, _, _, line_rms = _pca_line(px, py, n)
        if line_rms < line_tol:  # a flat surface ahead: a wall's contact point
            return KIND_CONTACT, hx[k], hy[k], 0.0
        ahead = (cx - hx[k]) * ux + (cy - hy[k]) * uy > 0.0
        if rad > 0.0 and rms < line_tol and 0.1 <= rad <= r_max and ahead:
            return KIND_CIRCLE, cx, cy, max(rad, 0.1)
    return KIND_CIRCLE, hx[k] + r_default * ux, hy[k] + r_default * uy, r_default


@nb.njit(cache=True)
def _wall(
    x: float,
    y: float,
    th: float,
    ranges: NDArray,
    skip: NDArray,
    threshold: float,
    prm: NDArray,
    segments: NDArray,
    hits: NDArray,
    work: NDArray,
) -> tuple[bool, float, float, float, float, int, float]:
    """The nearer wall at a side within ``threshold``.

    ``hits``: the echo points (:func:`_hits`), shape (16, 2); ``work``: scratch space,
    shape (2, 7).

    Returns ``(found, point x, point y, direction x, direction y, side, distance)``:
    the foot of the robot centre on the wall, the unit direction along the heading,
    +1 left / −1 right, and the distance from the centre [m].
    """
    line_tol, par_tol, max_range, use_map = prm[3], prm[4], prm[5], prm[6] > 0.5
    c, s = math.cos(th), math.sin(th)
    best = (False, 0.0, 0.0, 0.0, 0.0, 0, np.inf)
    px, py = work[0], work[1]
    for g in range(2):
        side = 1 if g == 0 else -1
        grp = _LEFT if g == 0 else _RIGHT
        a, b = grp[0], grp[1]
        if skip[a] or skip[b] or max(ranges[a], ranges[b]) >= threshold:
            continue
        if abs(ranges[a] - ranges[b]) > par_tol:
            continue  # a wall alongside: both 90° sonars of the side echo at similar ranges
        n = 0
        for i in grp:
            r = ranges[i]
            if r < threshold + 0.5 and r < max_range - 1e-6 and not skip[i]:
                px[n], py[n] = hits[i, 0], hits[i, 1]
                n += 1
        if n < 2:
            continue
        if use_map and segments.shape[0] > 0:
            j, ds, _, _ = _nearest_segment(px[1], py[1], segments)
            if ds > _SNAP:
                continue
            ex, ey = segments[j, 2] - segments[j, 0], segments[j, 3] - segments[j, 1]
            ne = max(math.sqrt(ex * ex + ey * ey), 1e-12)
            dx, dy = ex / ne, ey / ne
            _, dist, fx, fy = _nearest_segment(x, y, segments[j : j + 1])
        else:
            mx0, my0, dx, dy, rms = _pca_line(px, py, n)
            if rms > line_tol:
                continue
            off = -(x - mx0) * dy + (y - my0) * dx  # signed distance along the normal
            fx, fy, dist = x + off * dy, y - off * dx, abs(off)
        if dx * c + dy * s < 0.0:
            dx, dy = -dx, -dy
        if dist < best[6]:
            best = (True, fx, fy, dx, dy, side, dist)
    return best


def _perceive(
    pose: NDArray,
    ranges: NDArray,
    skip: NDArray,
    obstacle_threshold: NDArray,
    half_angle: NDArray,
    travel: NDArray,
    wall_threshold: NDArray,
    prm: NDArray,
    world: NDArray,
    circles: NDArray,
    segments: NDArray,
    robot_radius: float,
    hits: NDArray,
    obstacle: NDArray,
    kind: NDArray,
    wall: NDArray,
    side: NDArray,
) -> None:
    """Obstacle and wall percepts of M robots (flattened batch), written in place.

    Args:
        pose: Measured poses, shape (M, 3). ranges: Sonar ranges, shape (M, 16).
        hits: Their echo points (:func:`sonar_hits`), shape (M, 16, 2).
        skip: Echoes to ignore (leader, team mates), shape (M, 16).
        obstacle_threshold, half_angle, travel, wall_threshold: Per-robot range
            thresholds, "ahead" half-width and direction of travel (±1), shape (M,).
        prm: :meth:`PerceptionConfig.fit_params`.
        world: World of each robot, shape (M,); circles (B, K, 3) per world; segments
            (S, 4) shared.
        obstacle: Written ``[cx, cy, radius]``, shape (M, 3); kind (M,) int.
        wall: Written ``[px, py, dx, dy, distance]``, shape (M, 5); side (M,) int
            (0: no wall).
    """
    work = np.empty((pose.shape[0], 2, 7))
    for m in nb.prange(pose.shape[0]):
        x, y, th = pose[m, 0], pose[m, 1], pose[m, 2]
        circ = circles[world[m]]
        k, cx, cy, rad = _obstacle(
            x, y, th, ranges[m], skip[m], obstacle_threshold[m], half_angle[m], travel[m],
            prm, circ, segments, robot_radius, hits[m], work[m],
        )  # fmt: skip
        kind[m] = k
        obstacle[m, 0], obstacle[m, 1], obstacle[m, 2] = cx, cy, rad
        ok, fx, fy, dx, dy, sd, dist = _wall(
            x, y, th, ranges[m], skip[m], wall_threshold[m], prm, segments, hits[m], work[m]
        )
        side[m] = sd if ok else 0
        wall[m, 0], wall[m, 1], wall[m, 2], wall[m, 3], wall[m, 4] = fx, fy, dx, dy, dist


_perceive_serial, _perceive_parallel = serial_and_parallel(_perceive)


def perceive(
    pose: NDArray,
    ranges: NDArray,
    skip: NDArray,
    obstacle_threshold: NDArray,
    half_angle: NDArray,
    travel: NDArray,
    wall_threshold: NDArray,
    config: PerceptionConfig,
    world: NDArray,
    circles: NDArray,
    segments: NDArray,
    robot_radius: float,
    hits: NDArray | None = None,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Batched percepts: see :func:`_perceive`. Inputs flattened to M robots.

    ``hits``: the echo points if the caller has them (:func:`sonar_hits` of ``pose``
    and ``ranges``, shape (M, 16, 2)); computed otherwise.

    Returns:
        ``(obstacle (M, 3), kind (M,), wall (M, 5), side (M,))``.
    """
    M = pose.shape[0]
    if hits is None:
        hits, _ = sonar_hits(pose, ranges, config.max_range)
    obstacle = np.zeros((M, 3))
    kind = np.zeros(M, dtype=np.int64)
    wall = np.zeros((M, 5))
    side = np.zeros(M, dtype=np.int64)
    kernel = _perceive_parallel if M >= CONTROLLER_PARALLEL_MIN else _perceive_serial
    kernel(
        np.ascontiguousarray(pose, dtype=np.float64),
        np.ascontiguousarray(ranges, dtype=np.float64),
        np.ascontiguousarray(skip, dtype=np.bool_),
        np.ascontiguousarray(obstacle_threshold, dtype=np.float64),
        np.ascontiguousarray(half_angle, dtype=np.float64),
        np.ascontiguousarray(travel, dtype=np.float64),
        np.ascontiguousarray(wall_threshold, dtype=np.float64),
        config.fit_params(),
        np.ascontiguousarray(world, dtype=np.int64),
        np.ascontiguousarray(circles, dtype=np.float64),
        np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4),
        float(robot_radius),
        np.ascontiguousarray(hits, dtype=np.float64).reshape(M, 16, 2),
        obstacle,
        kind,
        wall,
        side,
    )
    return obstacle, kind, wall, side


# ---------------------------------------------------------------------- one robot
def fit_circle(points: ArrayLike) -> tuple[NDArray, float, float]:
    """Kåsa algebraic circle fit ``x² + y² + D x + E y + F = 0`` by least squares.

    Args:
        points: Shape (n, 2), n ≥ 3 [m].

    Returns:
        ``(centre (2,), radius, rms residual)`` [m].
    """
    p = np.asarray(points, dtype=float)
    cx, cy, r, rms = _kasa(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), len(p))
    return np.array([cx, cy]), float(max(r, 0.0)), float(rms)


def fit_line(points: ArrayLike) -> tuple[NDArray, NDArray, float]:
    """Total-least-squares line fit (PCA).

    Args:
        points: Shape (n, 2), n ≥ 2 [m].

    Returns:
        ``(centroid (2,), unit direction (2,), rms normal residual)``.
    """
    p = np.asarray(points, dtype=float)
    mx, my, dx, dy, rms = _pca_line(
        np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), len(p)
    )
    return np.array([mx, my]), np.array([dx, dy]), float(rms)


def _one_robot(
    pose: ArrayLike, ranges: ArrayLike, skip: ArrayLike | None, segments: ArrayLike | None,
    cfg: PerceptionConfig,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:  # fmt: skip
    """One robot's inputs of the compiled percepts: pose, ranges, skip, segments, hits."""
    p = np.asarray(pose, float)
    r = np.ascontiguousarray(ranges, dtype=float)
    sk = np.zeros(16, bool) if skip is None else np.asarray(skip, bool)
    segs = np.zeros((0, 4)) if segments is None else np.asarray(segments, float).reshape(-1, 4)
    return p, r, sk, segs, sonar_hits(p, r, cfg.max_range)[0]


def perceive_obstacle(
    pose: ArrayLike,
    ranges: ArrayLike,
    cfg: PerceptionConfig,
    threshold: float,
    *,
    skip: ArrayLike | None = None,
    segments: ArrayLike | None = None,
    circles: ArrayLike | None = None,
    robot_radius: float = 0.3,
    ahead_angle: float | None = None,
    travel: float = 1.0,
) -> Obstacle | None:
    """The nearest obstacle ahead of one robot within ``threshold`` of a sonar, or None.

    Args:
        pose: Robot pose (3,). ranges: Its 16 sonar ranges [m].
        cfg: Perception settings.
        threshold: Range threshold [m] (``obstacle_range``, or more for hysteresis).
        skip: Echoes to ignore (16,) bool.
        segments, circles: Map geometry, used with ``geometry="map"``.
        robot_radius: Radius of other robots (map mode: echoes on no map body) [m].
        ahead_angle: Half-width of the "ahead" sector (default ``cfg.ahead_angle``) [rad].
        travel: +1 driving forward, −1 backward (the sector flips to the rear).
    """
    p, r, sk, segs, hits = _one_robot(pose, ranges, skip, segments, cfg)
    kind, cx, cy, rad = _obstacle(
        p[0], p[1], p[2], r, sk, float(threshold),
        float(cfg.ahead_angle if ahead_angle is None else ahead_angle), float(travel),
        cfg.fit_params(),
        np.zeros((0, 3)) if circles is None else np.asarray(circles, float).reshape(-1, 3),
        segs, float(robot_radius), hits, np.empty((2, 7)),
    )  # fmt: skip
    if kind == KIND_NONE:
        return None
    return Obstacle(np.array([cx, cy]), float(rad), _KIND_NAMES[kind])


def perceive_wall(
    pose: ArrayLike,
    ranges: ArrayLike,
    cfg: PerceptionConfig,
    threshold: float,
    *,
    skip: ArrayLike | None = None,
    segments: ArrayLike | None = None,
) -> Wall | None:
    """The nearer wall at one robot's side within ``threshold``, or None.

    Args:
        pose: Robot pose (3,). ranges: Its 16 sonar ranges [m].
        cfg: Perception settings.
        threshold: Range threshold of the side sonars [m].
        skip: Echoes to ignore (16,) bool.
        segments: Map walls, used with ``geometry="map"``.
    """
    p, r, sk, segs, hits = _one_robot(pose, ranges, skip, segments, cfg)
    ok, fx, fy, dx, dy, side, dist = _wall(
        p[0], p[1], p[2], r, sk, float(threshold), cfg.fit_params(), segs, hits,
        np.empty((2, 7)),
    )  # fmt: skip
    if not ok:
        return None
    return Wall(np.array([fx, fy]), np.array([dx, dy]), int(side), float(dist))


def track_wall(
    point: ArrayLike, direction: ArrayLike, wall_point: ArrayLike, wall_dir: ArrayLike,
    smoothing: float,
) -> tuple[NDArray, NDArray]:  # fmt: skip
    """Followed walls' memories moved onto the latest fits, keeping their place along them.

    A line fitted once when wall following starts is off by a few degrees, and a
    virtual robot sliding along it drifts off the real wall by that much per metre.
    Each step the direction is low-passed toward the new fit (sign kept) and the point
    is projected onto the new line. Batched over leading axes.

    Args:
        point: Virtual robots on the remembered walls, shape (..., 2) [m].
        direction: Remembered unit directions, shape (..., 2).
        wall_point, wall_dir: This step's fitted walls, shape (..., 2) each.
        smoothing: Weight of the remembered direction, in [0, 1).

    Returns:
        ``(point, direction)`` on the refreshed lines, shape (..., 2) each.
    """
    p, d0 = np.asarray(point, float), np.asarray(direction, float)
    wp, wd = np.asarray(wall_point, float), np.asarray(wall_dir, float)
    new = np.where((np.sum(wd * d0, -1) >= 0)[..., None], wd, -wd)
    d = smoothing * d0 + (1.0 - smoothing) * new
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    along = np.sum((p - wp) * d, -1, keepdims=True)
    return wp + along * d, d
