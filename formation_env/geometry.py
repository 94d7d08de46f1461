"""Leader-follower formation geometry (thesis Sec. 3.2.1, 3.3, Fig. 3.2; SPEC §3).

For leader l and follower s::

    d_ls = ‖p_l − p_s‖
    β_ls = −θ_l + π + atan2(y_l − y_s, x_l − x_s)
    θ_ls = θ_l − θ_s
    γ_ls = θ_ls + β_ls

so the follower's desired position is ``p_l + d^d (cos(θ_l + β^d), sin(θ_l + β^d))``.
All functions broadcast over leading axes; angles are wrapped to (-π, π].

:func:`feasible_slots` moves a desired position that lies in a wall, an obstacle or
another room to the nearest free point on the leader's side. The thesis keeps the
slots rigid (it lists shape deformation as future work); this is the env's own rule,
used for its episode end and infos.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.kinematics import wrap_angle

__all__ = [
    "SLOT_MARGIN",
    "SLOT_SEARCH_RADIUS",
    "SLOT_SEARCH_STEP",
    "feasible_slots",
    "formation_errors",
    "formation_geometry",
    "pair_kinematics",
    "segment_distance",
    "slot_candidates",
    "slot_position",
]

#: Free space kept around a feasible slot beyond the robot radius [m].
SLOT_MARGIN = 0.1
#: Spacing of the candidate rings around a nominal slot, and of the points on a ring [m].
SLOT_SEARCH_STEP = 0.1
#: Radius of the outermost candidate ring [m].
SLOT_SEARCH_RADIUS = 3.0
#: Batches of at least this many slots use the thread-parallel compilation.
_PARALLEL_MIN_SLOTS = 256
_EPS = 1e-12


def formation_geometry(
    leader_pose: ArrayLike, follower_pose: ArrayLike
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Separation, bearing, relative heading and γ of a leader-follower pair.

    Args:
        leader_pose: Leader poses [x, y, theta], shape (..., 3), [m, m, rad].
        follower_pose: Follower poses, shape (..., 3).

    Returns:
        ``(d, beta, theta_ls, gamma)``, each shape (...) [m, rad, rad, rad].
    """
    pl = np.asarray(leader_pose, dtype=float)
    ps = np.asarray(follower_pose, dtype=float)
    dx = pl[..., 0] - ps[..., 0]
    dy = pl[..., 1] - ps[..., 1]
    d = np.hypot(dx, dy)
    beta = wrap_angle(-pl[..., 2] + np.pi + np.arctan2(dy, dx))
    theta_ls = wrap_angle(pl[..., 2] - ps[..., 2])
    gamma = wrap_angle(theta_ls + beta)
    return d, beta, theta_ls, gamma


def formation_errors(leader_pose: ArrayLike, follower_pose: ArrayLike, slot: ArrayLike) -> NDArray:
    """Formation errors ``e_d = d^d − d``, ``e_β = wrap(β^d − β)``, ``e_θ = wrap(θ^d − θ_ls)``.

    Args:
        leader_pose: Shape (..., 3) [m, m, rad].
        follower_pose: Shape (..., 3).
        slot: Desired ``(d^d, β^d, θ^d)``, shape (..., 3) [m, rad, rad].

    Returns:
        ``(e_d, e_beta, e_theta)`` stacked, shape (..., 3).
    """
    slot = np.asarray(slot, dtype=float)
    d, beta, theta_ls, _ = formation_geometry(leader_pose, follower_pose)
    return np.stack(
        [slot[..., 0] - d, wrap_angle(slot[..., 1] - beta), wrap_angle(slot[..., 2] - theta_ls)],
        axis=-1,
    )


def slot_position(leader_pose: ArrayLike, slot: ArrayLike) -> NDArray:
    """World position of a slot: ``p_l + d^d (cos(θ_l + β^d), sin(θ_l + β^d))``.

    Args:
        leader_pose: Shape (..., 3).
        slot: ``(d^d, β^d, ...)``, shape (..., ≥2).

    Returns:
        Positions, shape (..., 2) [m].
    """
    pl = np.asarray(leader_pose, dtype=float)
    slot = np.asarray(slot, dtype=float)
    ang = pl[..., 2] + slot[..., 1]
    return np.stack(
        [pl[..., 0] + slot[..., 0] * np.cos(ang), pl[..., 1] + slot[..., 0] * np.sin(ang)],
        axis=-1,
    )


def segment_distance(points: ArrayLike, segments: ArrayLike) -> NDArray:
    """Distance from points to segments.

    Args:
        points: Points, shape (..., 2) [m].
        segments: Segments ``[x1, y1, x2, y2]``, shape (S, 4) [m].

    Returns:
        Distances, shape (..., S) [m].
    """
    p = np.asarray(points, dtype=float)[..., None, :]
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
    u = np.clip(np.sum((p - a) * e, -1) / np.maximum(np.sum(e * e, -1), _EPS), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * e), axis=-1)


def pair_kinematics(
    d: ArrayLike,
    beta: ArrayLike,
    gamma: ArrayLike,
    v_l: ArrayLike,
    w_l: ArrayLike,
    v_s: ArrayLike,
    w_s: ArrayLike,
) -> NDArray:
    """Time derivatives of (d, β, θ_ls) for a leader-follower pair (Eq. 3.15).

    ``ḋ = v_s cos γ − v_l cos β``, ``β̇ = (−v_s sin γ + v_l sin β)/d − ω_l``,
    ``θ̇_ls = ω_l − ω_s``.

    Returns:
        ``(ḋ, β̇, θ̇_ls)`` stacked, shape (..., 3).
    """
    d, beta, gamma = (np.asarray(a, dtype=float) for a in (d, beta, gamma))
    v_l, w_l, v_s, w_s = (np.asarray(a, dtype=float) for a in (v_l, w_l, v_s, w_s))
    d_dot = v_s * np.cos(gamma) - v_l * np.cos(beta)  # Eq. (3.15)
    beta_dot = (-v_s * np.sin(gamma) + v_l * np.sin(beta)) / d - w_l  # Eq. (3.15)
    theta_dot = w_l - w_s + 0.0 * d  # Eq. (3.15)
    return np.stack(np.broadcast_arrays(d_dot, beta_dot, theta_dot), axis=-1)


def slot_candidates(
    step: float = SLOT_SEARCH_STEP, radius: float = SLOT_SEARCH_RADIUS
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The fixed candidate offsets searched around an infeasible slot.

    Ring k (k = 1 … round(radius / step)) has radius ``k · step`` and
    ``max(8, ceil(2π k))`` points at angles ``2π j / n_k`` (world frame, j = 0 … n_k − 1),
    so neighbouring points on a ring are at most ``step`` apart.

    Returns:
        ``(offsets, ring_start)``: offsets, shape (M, 2) [m], ring by ring outward;
        ring k's points are ``offsets[ring_start[k-1]:ring_start[k]]``, shape (K + 1,).
    """
    rings = round(radius / step)
    pts, start = [], [0]
    for k in range(1, rings + 1):  # constant table, built once
        n = max(8, math.ceil(2.0 * math.pi * k))
        ang = 2.0 * np.pi * np.arange(n) / n
        pts.append(k * step * np.stack([np.cos(ang), np.sin(ang)], axis=-1))
        start.append(start[-1] + n)
    return np.concatenate(pts), np.array(start, dtype=np.int64)


_OFFSETS, _RING_START = slot_candidates()


@nb.njit(cache=True, inline="always")
def _crosses(
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float
) -> bool:
    """True when segment AB meets segment CD (touching counts)."""
    rx, ry = bx - ax, by - ay
    sx, sy = dx - cx, dy - cy
    den = rx * sy - ry * sx
    if abs(den) < _EPS:
        return False
    qx, qy = cx - ax, cy - ay
    t = (qx * sy - qy * sx) / den
    u = (qx * ry - qy * rx) / den
    return 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0


@nb.njit(cache=True)
def _slot_free(
    x: float,
    y: float,
    lx: float,
    ly: float,
    segments: NDArray,
    circles: NDArray,
    bounds: NDArray,
    clear: float,
    min_leader: float,
) -> bool:
    """The feasibility rule of :func:`feasible_slots` for one point (x, y)."""
    if not (bounds[0] + clear <= x <= bounds[1] - clear):
        return False
    if not (bounds[2] + clear <= y <= bounds[3] - clear):
        return False
    if (x - lx) ** 2 + (y - ly) ** 2 < min_leader * min_leader:
        return False
    for c in range(circles.shape[0]):
        reach = circles[c, 2] + clear
        if (x - circles[c, 0]) ** 2 + (y - circles[c, 1]) ** 2 < reach * reach:
            return False
    for q in range(segments.shape[0]):
        x1, y1 = segments[q, 0], segments[q, 1]
        ex, ey = segments[q, 2] - x1, segments[q, 3] - y1
        ll = ex * ex + ey * ey
        u = ((x - x1) * ex + (y - y1) * ey) / ll if ll > _EPS else 0.0
        u = min(1.0, max(0.0, u))
        if (x - x1 - u * ex) ** 2 + (y - y1 - u * ey) ** 2 < clear * clear:
            return False
        if _crosses(lx, ly, x, y, x1, y1, segments[q, 2], segments[q, 3]):
            return False
    return True


def _feasible_kernel(
    leader: NDArray,
    nominal: NDArray,
    segments: NDArray,
    circles: NDArray,
    bounds: NDArray,
    clear: float,
    min_leader: float,
    offsets: NDArray,
    ring_start: NDArray,
    out: NDArray,
    found: NDArray,
) -> None:
    """Write the feasible slot of every (world, follower); see :func:`feasible_slots`."""
    B, N = nominal.shape[0], nominal.shape[1]
    for flat in nb.prange(B * N):
        b = flat // N
        k = flat % N
        px, py = nominal[b, k, 0], nominal[b, k, 1]
        lx, ly = leader[b, k, 0], leader[b, k, 1]
        circ = circles[b]
        out[b, k, 0], out[b, k, 1] = px, py
        found[b, k] = True
        if _slot_free(px, py, lx, ly, segments, circ, bounds, clear, min_leader):
            continue
        found[b, k] = False
        for ring in range(ring_start.shape[0] - 1):  # nearest ring first
            best, best_d = -1, math.inf
            for c in range(ring_start[ring], ring_start[ring + 1]):
                qx, qy = px + offsets[c, 0], py + offsets[c, 1]
                if _slot_free(qx, qy, lx, ly, segments, circ, bounds, clear, min_leader):
                    dl = (qx - lx) ** 2 + (qy - ly) ** 2
                    if dl < best_d:  # ties on a ring: the point nearest the leader
                        best, best_d = c, dl
            if best >= 0:
                out[b, k, 0] = px + offsets[best, 0]
                out[b, k, 1] = py + offsets[best, 1]
                found[b, k] = True
                break


_feasible_serial = nb.njit(cache=True)(_feasible_kernel)
_feasible_parallel = nb.njit(cache=True, parallel=True)(_feasible_kernel)


def feasible_slots(
    leader_xy: ArrayLike,
    nominal: ArrayLike,
    segments: ArrayLike,
    circles: ArrayLike,
    bounds: tuple[float, float, float, float] | None,
    radius: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The feasible slot of every follower of every world.

    With ``c = radius + SLOT_MARGIN``, a point p is *feasible* for a follower whose
    leader stands at p_l when

    1. the disc of radius c at p is free: ``‖p − centre‖ ≥ r_circle + c`` for every
       circle and the distance from p to every wall segment is ≥ c;
    2. p lies inside the map's bounds by c (unbounded maps: no bound);
    3. ``‖p − p_l‖ ≥ 2 radius + SLOT_MARGIN`` (the follower's body clears the leader's);
    4. the segment p_l → p meets no wall (the slot is in the leader's room).

    A feasible nominal slot is returned unchanged. Otherwise the rings of
    :func:`slot_candidates` around it (0.1 m apart, up to 3 m) are searched from the
    innermost outward; the first ring holding a feasible point gives the slot, and
    among that ring's feasible points the one nearest the leader (then the lowest
    index). When no candidate is feasible the nominal slot is returned and flagged.
    The rule is deterministic and depends only on the current geometry (no memory).
    The slots of different followers are moved independently (two may coincide).

    Args:
        leader_xy: Position of each follower's leader, shape (B, N, 2) [m].
        nominal: Nominal slot positions (:func:`slot_position`), shape (B, N, 2) [m].
        segments: Wall segments ``[x1, y1, x2, y2]`` shared by all worlds, shape (S, 4).
        circles: Circles ``[x, y, r]`` of each world, shape (B, K, 3) [m].
        bounds: ``(xmin, xmax, ymin, ymax)`` [m], or None when unbounded.
        radius: Robot collision radius [m].

    Returns:
        ``(slots, found)``: feasible slot positions, shape (B, N, 2) [m], and
        ``found`` (B, N): False where no candidate was feasible (the nominal slot).

    Raises:
        ValueError: shapes that do not match, or a radius that is not > 0.
    """
    lead = np.ascontiguousarray(leader_xy, dtype=np.float64)
    nom = np.ascontiguousarray(nominal, dtype=np.float64)
    seg = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4)
    circ = np.ascontiguousarray(circles, dtype=np.float64)
    if nom.ndim != 3 or nom.shape[-1] != 2:
        raise ValueError(f"nominal must have shape (B, N, 2), got {nom.shape}")
    if lead.shape != nom.shape:
        raise ValueError(f"leader_xy must have the shape of nominal {nom.shape}, got {lead.shape}")
    if circ.ndim != 3 or circ.shape[0] != nom.shape[0] or circ.shape[-1] != 3:
        raise ValueError(f"circles must have shape ({nom.shape[0]}, K, 3), got {circ.shape}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be finite and > 0 [m], got {radius!r}")
    box = np.array([-np.inf, np.inf, -np.inf, np.inf] if bounds is None else bounds, float)
    out = np.empty_like(nom)
    found = np.empty(nom.shape[:2], dtype=np.bool_)
    kernel = (
        _feasible_parallel
        if nom.shape[0] * nom.shape[1] >= _PARALLEL_MIN_SLOTS
        else (_feasible_serial)
    )
    kernel(
        lead,
        nom,
        seg,
        circ,
        box,
        float(radius) + SLOT_MARGIN,
        2.0 * float(radius) + SLOT_MARGIN,
        _OFFSETS,
        _RING_START,
        out,
        found,
    )
    return out, found
