"""Leader-follower formation geometry (thesis Sec. 3.2.1, 3.3, Fig. 3.2).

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

from formation_env.jit import serial_and_parallel
from formation_env.kinematics import wrap_angle

__all__ = [
    "SLOT_MARGIN",
    "SLOT_SEARCH_RADIUS",
    "SLOT_SEARCH_STEP",
    "SLOT_SPACING_MARGIN",
    "feasible_slots",
    "formation_errors",
    "formation_geometry",
    "pair_kinematics",
    "point_segment_sq",
    "segment_distance",
    "segment_offset",
    "slot_candidates",
    "slot_position",
]

#: Free space kept around a feasible slot beyond the robot radius [m].
SLOT_MARGIN = 0.1
#: Feasible slots are at least ``2 radius + SLOT_SPACING_MARGIN`` apart: room for one
#: follower to settle past another's, as the formations' own 1 m spacing has [m].
SLOT_SPACING_MARGIN = 0.4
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
    """Distance from points to segments: the point-to-segment primitive for numpy
    callers (:func:`segment_offset` for compiled code).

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


_RINGS, _STARTS = slot_candidates()
# the kernel's table: ring 0 is the nominal slot itself, then the candidate rings
_OFFSETS = np.concatenate([np.zeros((1, 2)), _RINGS])
_RING_START = np.concatenate([[0], _STARTS + 1])
_RING_RADIUS = SLOT_SEARCH_STEP * np.arange(len(_RING_START) - 1)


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


@nb.njit(cache=True, inline="always")
def segment_offset(px: float, py: float, x1: float, y1: float, x2: float, y2: float) -> tuple:
    """``(dx, dy)`` from the point of the segment (x1, y1)–(x2, y2) nearest to (px, py)
    to (px, py): the point-to-segment primitive of compiled code (the simulator's
    collisions and sonar culling, the feasible slots). :func:`segment_distance` is the
    same for numpy callers. A segment shorter than 1e-6 m is its first end point.
    """
    ex, ey = x2 - x1, y2 - y1
    ll = ex * ex + ey * ey
    u = ((px - x1) * ex + (py - y1) * ey) / ll if ll > _EPS else 0.0
    u = min(1.0, max(0.0, u))
    return px - (x1 + u * ex), py - (y1 + u * ey)


@nb.njit(cache=True, inline="always")
def point_segment_sq(px: float, py: float, x1: float, y1: float, x2: float, y2: float) -> float:
    """Squared distance from point (px, py) to the segment (x1, y1)–(x2, y2) [m²]."""
    dx, dy = segment_offset(px, py, x1, y1, x2, y2)
    return dx * dx + dy * dy


_to_segment_sq = point_segment_sq


@nb.njit(cache=True, inline="always")
def _to_segment(px: float, py: float, x1: float, y1: float, x2: float, y2: float) -> float:
    """Distance from point (px, py) to the segment (x1, y1)–(x2, y2)."""
    return math.sqrt(_to_segment_sq(px, py, x1, y1, x2, y2))


@nb.njit(cache=True, inline="always")
def _to_ray(px: float, py: float, ex: float, ey: float, lx: float, ly: float) -> float:
    """Distance from (px, py) to the half-line from (ex, ey) pointing away from (lx, ly)."""
    ux, uy = ex - lx, ey - ly
    norm = math.hypot(ux, uy)
    if norm < _EPS:
        return 0.0
    ux, uy = ux / norm, uy / norm
    t = max(0.0, (px - ex) * ux + (py - ey) * uy)
    return math.hypot(px - ex - t * ux, py - ey - t * uy)


@nb.njit(cache=True)
def _best_on_ring(
    px: float,
    py: float,
    lx: float,
    ly: float,
    offsets: NDArray,
    first: int,
    stop: int,
    segments: NDArray,
    boxes: NDArray,
    walls: NDArray,
    n_walls: int,
    cross: NDArray,
    n_cross: int,
    circles: NDArray,
    near: NDArray,
    n_near: int,
    bounds: NDArray,
    clear: float,
    min_leader: float,
) -> int:
    """The feasible candidate ``p + offsets[first:stop]`` nearest the leader, or −1.

    The feasibility rule of :func:`feasible_slots`. Only the walls ``walls[:n_walls]``
    are checked for clearance, ``cross[:n_cross]`` for crossing the segment
    leader -> candidate, and the circles ``near[:n_near]``: the caller leaves out
    those that provably cannot matter. ``boxes`` holds each wall's bounding box
    ``[xmin, xmax, ymin, ymax]``, shape (S, 4). (One call per ring: array arguments
    cost a reference count per call.)
    """
    best, best_d = -1, math.inf
    for c in range(first, stop):
        x, y = px + offsets[c, 0], py + offsets[c, 1]
        free = bounds[0] + clear <= x <= bounds[1] - clear
        free = free and bounds[2] + clear <= y <= bounds[3] - clear
        dl = (x - lx) ** 2 + (y - ly) ** 2
        free = free and dl >= min_leader * min_leader and dl < best_d
        i = 0
        while free and i < n_near:
            q = near[i]
            reach = circles[q, 2] + clear
            free = (x - circles[q, 0]) ** 2 + (y - circles[q, 1]) ** 2 >= reach * reach
            i += 1
        i = 0
        while free and i < n_walls:
            q = walls[i]
            i += 1
            if (  # outside the wall's bounding box grown by the clearance: clear of it
                x < boxes[q, 0] - clear
                or x > boxes[q, 1] + clear
                or y < boxes[q, 2] - clear
                or y > boxes[q, 3] + clear
            ):
                continue
            x1, y1, x2, y2 = segments[q, 0], segments[q, 1], segments[q, 2], segments[q, 3]
            free = _to_segment_sq(x, y, x1, y1, x2, y2) >= clear * clear
        i = 0
        while free and i < n_cross:
            q = cross[i]
            i += 1
            if (  # bounding boxes apart: the segments cannot meet
                max(x, lx) < boxes[q, 0]
                or min(x, lx) > boxes[q, 1]
                or max(y, ly) < boxes[q, 2]
                or min(y, ly) > boxes[q, 3]
            ):
                continue
            x1, y1, x2, y2 = segments[q, 0], segments[q, 1], segments[q, 2], segments[q, 3]
            free = not _crosses(lx, ly, x, y, x1, y1, x2, y2)
        if free:  # ties on a ring: the point nearest the leader, then the first
            best, best_d = c, dl
    return best


def _feasible_kernel(
    leader: NDArray,
    nominal: NDArray,
    segments: NDArray,
    circles: NDArray,
    keep_out: NDArray,
    rooms: NDArray,
    bounds: NDArray,
    clear: float,
    min_leader: float,
    spread: float,
    separate: bool,
    offsets: NDArray,
    ring_start: NDArray,
    ring_radius: NDArray,
    out: NDArray,
    found: NDArray,
) -> None:
    """Write the feasible slot of every (world, follower); see :func:`feasible_slots`.

    Ring 0 of ``offsets`` is the nominal slot itself. The search skips what cannot
    change its result: rings too small to clear the nearest wall, circle or the
    leader (a point at distance ρ from the nominal slot p is at most ρ nearer any
    shape than p) or to leave the shadow, seen from the leader, of a wall between it
    and p, walls farther than ρ + clearance from p, walls farther than ρ from the
    segment leader -> p (the segment leader -> candidate stays within ρ of it), and
    circles farther than ρ + clearance.
    """
    B, N = nominal.shape[0], nominal.shape[1]
    S, K = segments.shape[0], circles.shape[1] + keep_out.shape[0]
    boxes = np.empty((S, 4))
    for q in range(S):
        boxes[q, 0] = min(segments[q, 0], segments[q, 2])
        boxes[q, 1] = max(segments[q, 0], segments[q, 2])
        boxes[q, 2] = min(segments[q, 1], segments[q, 3])
        boxes[q, 3] = max(segments[q, 1], segments[q, 3])
    tol = 1e-9
    reach = ring_radius[-1] + clear
    for b in nb.prange(B):
        # the followers of a world in order: an assigned slot is a disc (``spread``)
        # that the later ones keep their clearance from (2 r + spacing margin apart)
        ext = np.empty((K + N, 3))
        ext[: circles.shape[1]] = circles[b]
        ext[circles.shape[1] : K] = keep_out  # the doorways, kept free
        for k in range(N):
            lx, ly = leader[b, k, 0], leader[b, k, 1]
            box = bounds.copy()
            for q in range(rooms.shape[0]):  # the leader's room, when the map names rooms
                if rooms[q, 0] < lx < rooms[q, 1] and rooms[q, 2] < ly < rooms[q, 3]:
                    box[0], box[1] = max(box[0], rooms[q, 0]), min(box[1], rooms[q, 1])
                    box[2], box[3] = max(box[2], rooms[q, 2]), min(box[3], rooms[q, 3])
                    break
            x, y, ok = _feasible_one(
                nominal[b, k, 0], nominal[b, k, 1], lx, ly, segments, boxes,
                ext[: K + k] if separate else ext[:K], box, clear, min_leader, offsets,
                ring_start, ring_radius, reach, tol,
            )  # fmt: skip
            out[b, k, 0], out[b, k, 1], found[b, k] = x, y, ok
            ext[K + k, 0], ext[K + k, 1], ext[K + k, 2] = x, y, spread


@nb.njit(cache=True)
def _feasible_one(
    px: float, py: float, lx: float, ly: float, segments: NDArray, boxes: NDArray,
    circ: NDArray, bounds: NDArray, clear: float, min_leader: float, offsets: NDArray,
    ring_start: NDArray, ring_radius: NDArray, reach: float, tol: float,
) -> tuple[float, float, bool]:  # fmt: skip
    """The feasible slot of one follower (the rule of :func:`feasible_slots`).

    Returns ``(x, y, found)``: the nominal slot and False when nothing is feasible.
    """
    S, K = segments.shape[0], circ.shape[0]
    all_walls = np.arange(S)
    all_circles = np.arange(K)
    nominal_ok = _best_on_ring(
        px, py, lx, ly, offsets, ring_start[0], ring_start[1], segments, boxes, all_walls,
        S, all_walls, S, circ, all_circles, K, bounds, clear, min_leader,
    )  # fmt: skip
    if nominal_ok >= 0:
        return px, py, True
    to_wall, to_line, to_circle = np.empty(S), np.empty(S), np.empty(K)
    walls, cross, near = np.empty(S, np.int64), np.empty(S, np.int64), np.empty(K, np.int64)
    rho_min = min_leader - math.hypot(px - lx, py - ly)
    for q in range(S):
        if (  # the wall's bounding box beyond the search's reach from p and the leader
            max(px, lx) < boxes[q, 0] - reach
            or min(px, lx) > boxes[q, 1] + reach
            or max(py, ly) < boxes[q, 2] - reach
            or min(py, ly) > boxes[q, 3] + reach
        ):
            to_wall[q] = to_line[q] = math.inf
            continue
        x1, y1, x2, y2 = segments[q, 0], segments[q, 1], segments[q, 2], segments[q, 3]
        to_wall[q] = _to_segment(px, py, x1, y1, x2, y2)
        rho_min = max(rho_min, clear - to_wall[q])
        if _crosses(lx, ly, px, py, x1, y1, x2, y2):
            to_line[q] = 0.0
            # p lies in the wall's shadow seen from the leader: a feasible point is
            # out of it, across the wall with the clearance or past a shadow edge
            rho_min = max(
                rho_min,
                min(
                    to_wall[q] + clear,
                    min(_to_ray(px, py, x1, y1, lx, ly), _to_ray(px, py, x2, y2, lx, ly)),
                ),
            )
        else:
            to_line[q] = min(
                min(_to_segment(x1, y1, lx, ly, px, py), _to_segment(x2, y2, lx, ly, px, py)),
                min(_to_segment(lx, ly, x1, y1, x2, y2), to_wall[q]),
            )
    for c in range(K):
        to_circle[c] = math.hypot(px - circ[c, 0], py - circ[c, 1]) - circ[c, 2]
        rho_min = max(rho_min, clear - to_circle[c])
    for ring in range(1, ring_start.shape[0] - 1):  # nearest ring first
        rho = ring_radius[ring]
        if rho + tol < rho_min:
            continue
        n_walls = n_cross = n_near = 0
        for q in range(S):
            if to_wall[q] < rho + clear + tol:
                walls[n_walls] = q
                n_walls += 1
            if to_line[q] <= rho + tol:
                cross[n_cross] = q
                n_cross += 1
        for c in range(K):
            if to_circle[c] < rho + clear + tol:
                near[n_near] = c
                n_near += 1
        best = _best_on_ring(
            px, py, lx, ly, offsets, ring_start[ring], ring_start[ring + 1], segments,
            boxes, walls, n_walls, cross, n_cross, circ, near, n_near, bounds, clear,
            min_leader,
        )  # fmt: skip
        if best >= 0:
            return px + offsets[best, 0], py + offsets[best, 1], True
    return px, py, False


_feasible_serial, _feasible_parallel = serial_and_parallel(_feasible_kernel)


def feasible_slots(
    leader_xy: ArrayLike,
    nominal: ArrayLike,
    segments: ArrayLike,
    circles: ArrayLike,
    bounds: tuple[float, float, float, float] | None,
    radius: float,
    rooms: ArrayLike | None = None,
    separate: bool = True,
    doors: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The feasible slot of every follower of every world.

    With ``c = radius + SLOT_MARGIN``, a point p is *feasible* for a follower whose
    leader stands at p_l when

    1. the disc of radius c at p is free: ``‖p − centre‖ ≥ r_circle + c`` for every
       circle and the distance from p to every wall segment is ≥ c;
    2. p lies inside the map's bounds by c (unbounded maps: no bound);
    3. ``‖p − p_l‖ ≥ 2 radius + SLOT_MARGIN`` (the follower's body clears the leader's);
    4. the segment p_l → p meets no wall, and p lies in the room the leader stands in
       when the map names its rooms (``rooms``): the slot is in the leader's room, not
       seen through a door into the next one;
    5. with ``separate``, p is at least ``2 radius + SLOT_SPACING_MARGIN`` from the
       feasible slots of the followers before it (follower order): the slots can all
       be held at once, and a follower can settle past another;
    6. with ``doors`` (the map's doorways), p is at least half a door's width plus c
       from its middle: a slot never blocks the way through a door.

    A feasible nominal slot is returned unchanged. Otherwise the rings of
    :func:`slot_candidates` around it (0.1 m apart, up to 3 m) are searched from the
    innermost outward; the first ring holding a feasible point gives the slot, and
    among that ring's feasible points the one nearest the leader (then the lowest
    index). When no candidate is feasible the nominal slot is returned and flagged.
    The rule is deterministic and depends only on the current geometry (no memory).

    Args:
        leader_xy: Position of each follower's leader, shape (B, N, 2) [m].
        nominal: Nominal slot positions (:func:`slot_position`), shape (B, N, 2) [m].
        segments: Wall segments ``[x1, y1, x2, y2]`` shared by all worlds, shape (S, 4).
        circles: Circles ``[x, y, r]`` of each world, shape (B, K, 3) [m].
        bounds: ``(xmin, xmax, ymin, ymax)`` [m], or None when unbounded.
        radius: Robot collision radius [m].
        rooms: The map's rooms ``[xmin, xmax, ymin, ymax]``, shape (R, 4) [m], or None.
        separate: Keep each slot apart from the slots of the followers before it.
        doors: Segments across the map's doorways, shape (D, 4) [m], or None.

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
    room = np.zeros((0, 4)) if rooms is None else np.asarray(rooms, float).reshape(-1, 4)
    door = np.zeros((0, 4)) if doors is None else np.asarray(doors, float).reshape(-1, 4)
    keep_out = np.concatenate(
        [(door[:, :2] + door[:, 2:]) / 2, np.hypot(*(door[:, 2:] - door[:, :2]).T)[:, None] / 2],
        axis=1,
    )
    out = np.empty_like(nom)
    found = np.empty(nom.shape[:2], dtype=np.bool_)
    kernel = _feasible_parallel if nom.shape[0] >= _PARALLEL_MIN_SLOTS // 4 else (_feasible_serial)
    kernel(
        lead,
        nom,
        seg,
        circ,
        keep_out,
        room,
        box,
        float(radius) + SLOT_MARGIN,
        2.0 * float(radius) + SLOT_MARGIN,
        2.0 * float(radius) + SLOT_SPACING_MARGIN - (float(radius) + SLOT_MARGIN),
        bool(separate),
        _OFFSETS,
        _RING_START,
        _RING_RADIUS,
        out,
        found,
    )
    return out, found
