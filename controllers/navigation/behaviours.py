"""Single-robot behaviours of the DES experts (thesis Sec. 5.2), as compiled scalar laws.

Each law is a scalar numba function (called directly by the compiled leader step) and,
for numpy callers, a generalized ufunc over arbitrary leading batch axes: the
:mod:`formation_env.kinematics` pattern, one implementation of each.

* :func:`point_control`: static feedback linearization of the offset point
  ``p + o (cos θ, sin θ)`` toward a (moving) target (Eq. 2.8–2.9)::

      u = ṗ_t + k (p_t − p^n),  |u| ≤ v_cap,  [v, ω] = A(θ)⁻¹ u,
      A(θ)⁻¹ = [[cos θ, sin θ], [−sin θ / o, cos θ / o]]

* :func:`orbit_command`: an obstacle as a virtual leader at its centre with heading
  α (Eq. 5.1) and zero inputs; the robot holds ``z^d = [d_max, β^d]`` with the
  static FL law of Eq. 3.18, ``ż = K (z^d − z)``. With the virtual leader at rest
  the offset point's velocity in polar form is ``ḋ r̂ + d β̇ t̂`` (φ = α + β), so the
  law is point control with ``u = k1 (d^d − d) r̂ + k2 d e_β t̂``; an optional
  ``direction`` forces the way round (clustered obstacles, hysteresis).
* :func:`single_obstacle_target` (Eq. 5.1–5.2) and :func:`cluster_target`
  (Eq. 5.3–5.4): the virtual leader's heading and the bearing to hold.
* :func:`wall_target`: the sliding virtual leader of wall following (Sec. 5.2.2).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.kinematics import wrap_angle, wrap_scalar

__all__ = [
    "bearing_from",
    "cluster_target",
    "orbit_command",
    "point_control",
    "single_obstacle_target",
    "wall_target",
]


@nb.njit(cache=True)
def point_step(
    x: float, y: float, th: float, tx: float, ty: float, vx: float, vy: float,
    k: float, o: float, v_cap: float,
) -> tuple[float, float]:  # fmt: skip
    """Scalar :func:`point_control`: ``(v, ω)`` of one robot."""
    c, s = math.cos(th), math.sin(th)
    ux = vx + k * (tx - (x + o * c))  # Eq. (2.8)
    uy = vy + k * (ty - (y + o * s))
    speed = math.sqrt(ux * ux + uy * uy)
    if speed > v_cap:
        ux, uy = ux * v_cap / speed, uy * v_cap / speed
    return ux * c + uy * s, (-ux * s + uy * c) / o  # Eq. (2.9)


@nb.njit(cache=True)
def bearing_step(cx: float, cy: float, heading: float, px: float, py: float) -> float:
    """Scalar :func:`bearing_from`."""
    return wrap_scalar(-heading + math.pi + math.atan2(cy - py, cx - px))


@nb.njit(cache=True)
def orbit_step(
    x: float, y: float, th: float, cx: float, cy: float, heading: float, d_d: float,
    beta_d: float, direction: float, k1: float, k2: float, o: float, v_cap: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Scalar :func:`orbit_command`: ``(v, ω, e_β)`` of one robot."""
    c, s = math.cos(th), math.sin(th)
    px, py = x + o * c, y + o * s
    rx, ry = px - cx, py - cy
    d = max(math.sqrt(rx * rx + ry * ry), 1e-9)
    e = wrap_scalar(beta_d - bearing_step(cx, cy, heading, px, py))
    if direction > 0 and e < 0:
        e += 2 * math.pi
    if direction < 0 and e > 0:
        e -= 2 * math.pi
    rhx, rhy = rx / d, ry / d
    thx, thy = -rhy, rhx  # direction of increasing β
    ux = k1 * (d_d - d) * rhx + k2 * d * e * thx
    uy = k1 * (d_d - d) * rhy + k2 * d * e * thy
    speed = math.sqrt(ux * ux + uy * uy)
    if speed > v_cap:
        ux, uy = ux * v_cap / speed, uy * v_cap / speed
    return ux * c + uy * s, (-ux * s + uy * c) / o, e  # Eq. (2.9)


@nb.guvectorize(
    ["void(float64[:], float64[:], float64[:], float64, float64, float64, float64[:], float64[:])"],
    "(n),(m),(m),(),(),()->(),()",
    cache=True,
)
def _point_gu(pose, target, vel, k, o, cap, v, w):
    v[0], w[0] = point_step(
        pose[0], pose[1], pose[2], target[0], target[1], vel[0], vel[1], k, o, cap
    )


@nb.guvectorize(
    [
        "void(float64[:], float64[:], float64, float64, float64, float64, float64, float64, "
        "float64, float64, float64[:], float64[:], float64[:])"
    ],
    "(n),(m),(),(),(),(),(),(),(),()->(),(),()",
    cache=True,
)
def _orbit_gu(pose, centre, heading, d_d, beta_d, direction, k1, k2, o, cap, v, w, e):
    v[0], w[0], e[0] = orbit_step(
        pose[0], pose[1], pose[2], centre[0], centre[1], heading, d_d, beta_d, direction,
        k1, k2, o, cap,
    )  # fmt: skip


def point_control(
    pose: ArrayLike, target: ArrayLike, target_vel: ArrayLike, k: float, o: float, v_cap: float
) -> tuple[NDArray, NDArray]:
    """Offset-point tracking (Eq. 2.8–2.9).

    Args:
        pose: Robot poses, shape (..., 3) [m, m, rad].
        target: Target points, shape (..., 2) [m].
        target_vel: Target velocities (feed-forward), shape (..., 2) [m/s].
        k: Position gain [1/s].
        o: Offset of the controlled point [m].
        v_cap: Bound on the offset point's speed [m/s].

    Returns:
        ``(v, omega)``, shape (...) each [m/s, rad/s].
    """
    p, t, tv = (np.asarray(a, dtype=float) for a in (pose, target, target_vel))
    v, w = _point_gu(p, t, tv, float(k), float(o), float(v_cap))
    return np.asarray(v), np.asarray(w)


def single_obstacle_target(
    centre: ArrayLike, radius: ArrayLike, waypoint: ArrayLike, turning_radius: float
) -> tuple[NDArray, NDArray, NDArray]:
    """Virtual-leader heading and the bearing magnitude to hold (Eq. 5.1–5.2).

    Args:
        centre: Obstacle centres, shape (..., 2) [m].
        radius: Obstacle radii, shape (...) [m].
        waypoint: Current waypoints, shape (..., 2) [m].
        turning_radius: The robot's turning radius (0.5 m for the P3AT) [m].

    Returns:
        ``(alpha_head, d_max, |beta^d|)``, shape (...) each [rad, m, rad]; |β^d| = 0 when
        the waypoint lies inside the d_max circle.
    """
    c, wp = np.asarray(centre, float), np.asarray(waypoint, float)
    d_max = np.asarray(radius, float) + turning_radius
    rel = wp - c
    alpha = np.arctan2(rel[..., 1], rel[..., 0])  # Eq. (5.1)
    dist = np.linalg.norm(rel, axis=-1)
    beta = np.arccos(np.clip(d_max / np.maximum(dist, 1e-12), 0.0, 1.0))  # Eq. (5.2)
    return alpha, d_max, beta


def cluster_target(
    centre1: ArrayLike, centre2: ArrayLike, waypoint: ArrayLike
) -> tuple[NDArray, NDArray]:
    """Heading of obstacle 2's virtual leader and the bearing of P2 (Eq. 5.3–5.4).

    Args:
        centre1: The obstacle being avoided, shape (..., 2) [m].
        centre2: The newly met obstacle of the cluster, shape (..., 2) [m].
        waypoint: Current waypoint, shape (..., 2) [m].

    Returns:
        ``(theta_h, beta^d)``, shape (...) each [rad].
    """
    c1, c2, wp = (np.asarray(a, float) for a in (centre1, centre2, waypoint))
    theta_h = np.arctan2(c2[..., 1] - c1[..., 1], c2[..., 0] - c1[..., 0])  # Eq. (5.3)
    beta_d = wrap_angle(
        np.pi + np.arctan2(wp[..., 1] - c2[..., 1], wp[..., 0] - c2[..., 0]) - theta_h
    )  # Eq. (5.4)
    return theta_h, beta_d


def bearing_from(centre: ArrayLike, heading: ArrayLike, point: ArrayLike) -> NDArray:
    """β of a point seen from a virtual leader, ``−θ_l + π + atan2(y_l − y, x_l − x)``."""
    c, p = np.asarray(centre, float), np.asarray(point, float)
    return wrap_angle(
        -np.asarray(heading, float)
        + np.pi
        + np.arctan2(c[..., 1] - p[..., 1], c[..., 0] - p[..., 0])
    )


def orbit_command(
    pose: ArrayLike,
    centre: ArrayLike,
    heading: ArrayLike,
    d_d: ArrayLike,
    beta_d: ArrayLike,
    direction: ArrayLike,
    *,
    k1: float,
    k2: float,
    o: float,
    v_cap: float,
) -> tuple[NDArray, NDArray, NDArray]:
    """Hold ``[d_max, β^d]`` about a static virtual leader (Eq. 3.18 with u_l = 0).

    Args:
        pose: Robot poses, shape (..., 3).
        centre: Virtual leader positions, shape (..., 2).
        heading: Virtual leader headings α or θ_h, shape (...) [rad].
        d_d: Desired distance d_max, shape (...) [m].
        beta_d: Desired bearing, shape (...) [rad].
        direction: +1 to increase β, −1 to decrease it, 0 the shorter way, shape (...).
        k1, k2: Gains of Eq. 3.18 [1/s].
        o: Offset of the controlled point [m].
        v_cap: Speed bound of the offset point [m/s].

    Returns:
        ``(v, omega, e_beta)``, shape (...) each; e_β is the bearing error along the way.
    """
    args = (np.asarray(a, float) for a in (pose, centre, heading, d_d, beta_d, direction))
    v, w, e = _orbit_gu(*args, float(k1), float(k2), float(o), float(v_cap))
    return np.asarray(v), np.asarray(w), np.asarray(e)


def wall_target(
    leader_point: ArrayLike, wall_dir: ArrayLike, side: ArrayLike, d_wall: float
) -> NDArray:
    """Where the robot should be relative to the sliding virtual leader (Sec. 5.2.2).

    The robot holds ``d_wall`` and β = −π/2 (wall on its left, ``side`` = +1) or +π/2
    (on its right): ``p = p_vl + d_wall (cos(θ_w + β), sin(θ_w + β))``.

    Args:
        leader_point: Virtual leader on the wall, shape (..., 2) [m].
        wall_dir: Unit wall direction (the virtual leader's heading), shape (..., 2).
        side: +1 wall on the robot's left, −1 on its right, shape (...).
        d_wall: Distance to hold [m].

    Returns:
        Target point, shape (..., 2) [m].
    """
    w = np.asarray(wall_dir, float)
    s = np.asarray(side, float)[..., None]
    normal = np.stack([w[..., 1], -w[..., 0]], -1)  # β = −π/2: to the right of the wall
    return np.asarray(leader_point, float) + s * d_wall * normal
