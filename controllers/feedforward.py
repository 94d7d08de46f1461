"""Feed-forward command generation for a virtual follower (Eq. 3.1–3.3, Sec. 3.2.1).

The slot is a point fixed in the leader frame, ``(o_x, o_y) = d^d (cos β^d, sin β^d)``.
Its world position and velocity follow from the leader's motion (Eq. 3.1)::

    p^f = p_l + R(θ_l) (o_x, o_y)
    ẋ^f = v_l cos θ_l − ω_l (o_x sin θ_l + o_y cos θ_l)
    ẏ^f = v_l sin θ_l + ω_l (o_x cos θ_l − o_y sin θ_l)

and the unicycle that traces it has (Eq. 3.2, 3.3)::

    v^f = ±√(ẋ^f² + ẏ^f²)                 sign of v_l − ω_l o_y (forward/backward)
    θ^f = atan2(ẏ^f, ẋ^f) + kπ            k = 1 when driving backward
    ω^f = (ÿ^f ẋ^f − ẍ^f ẏ^f)/(ẋ^f² + ẏ^f²)

θ^f is the heading of the feed-forward velocity, not θ_l, and ω^f is the exact Eq. 3.2
form using the leader's accelerations; the thesis's ω^f = ω_l (Eq. 3.6–3.7) holds only
for constant (v_l, ω_l). When |v^f| falls below ``rest_speed`` the virtual follower is at
rest, ω^f is undefined, and the controllers switch to posture stabilization toward the
slot with heading θ_l − θ^d (remark after Eq. 3.6).

While the formation turns, a follower on its slot heads ``atan2(ω_l o_x, v_l − ω_l o_y)``
away from the leader (Sec. 3.2.1), so Table 3.1's θ^d = 0 is geometrically unreachable;
:func:`achievable_heading` gives that offset and :func:`achievable_orientation_error`
the orientation error measured against it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.geometry import formation_geometry
from formation_env.kinematics import wrap_angle

__all__ = [
    "FeedForward",
    "achievable_heading",
    "achievable_orientation_error",
    "feedforward",
    "slot_offset",
]

#: Default speed [m/s] of the virtual follower below which it is treated as at rest.
REST_SPEED = 1e-3


class FeedForward(NamedTuple):
    """Desired pose and velocities of the virtual follower.

    Attributes:
        pose: Desired pose [x^f, y^f, theta^f], shape (..., 3), [m, m, rad].
        v: Desired linear velocity v^f, shape (...) [m/s] (negative: backward).
        omega: Desired angular velocity ω^f, shape (...) [rad/s] (0 where at rest).
        at_rest: True where |v^f| < rest_speed, shape (...); there ``pose[..., 2]`` is
            the slot heading θ_l − θ^d and the controllers stabilize the posture.
    """

    pose: NDArray[np.float64]
    v: NDArray[np.float64]
    omega: NDArray[np.float64]
    at_rest: NDArray[np.bool_]


def slot_offset(slot: ArrayLike) -> tuple[NDArray, NDArray]:
    """Slot offset in the leader frame, ``(o_x, o_y) = d^d (cos β^d, sin β^d)``.

    Args:
        slot: ``(d^d, β^d, ...)``, shape (..., ≥2), [m, rad].

    Returns:
        ``(o_x, o_y)``, each shape (...) [m].
    """
    slot = np.asarray(slot, dtype=float)
    return slot[..., 0] * np.cos(slot[..., 1]), slot[..., 0] * np.sin(slot[..., 1])


def feedforward(
    leader_pose: ArrayLike,
    leader_vel: ArrayLike,
    leader_acc: ArrayLike,
    slot: ArrayLike,
    *,
    rest_speed: float = REST_SPEED,
) -> FeedForward:
    """Feed-forward pose and velocities of the virtual follower on a slot (Eq. 3.1–3.3).

    Args:
        leader_pose: Leader pose [x, y, theta], shape (..., 3), [m, m, rad].
        leader_vel: Leader velocities [v_l, omega_l], shape (..., 2), [m/s, rad/s].
        leader_acc: Leader accelerations [a_l, alpha_l], shape (..., 2), [m/s², rad/s²].
        slot: Desired formation values [d^d, beta^d, theta^d], shape (..., 3).
        rest_speed: Speed [m/s] below which the virtual follower is at rest.

    Returns:
        The :class:`FeedForward` (pose, v, omega, at_rest) over the broadcast batch shape.

    Raises:
        ValueError: If ``rest_speed`` is not positive.
    """
    if not rest_speed > 0.0:
        raise ValueError(f"rest_speed must be > 0 [m/s], got {rest_speed!r}")
    pl = np.asarray(leader_pose, dtype=float)
    vel = np.asarray(leader_vel, dtype=float)
    acc = np.asarray(leader_acc, dtype=float)
    slot = np.asarray(slot, dtype=float)
    v, w = vel[..., 0], vel[..., 1]
    a, alpha = acc[..., 0], acc[..., 1]
    ox, oy = slot_offset(slot)
    c, s = np.cos(pl[..., 2]), np.sin(pl[..., 2])
    rx = ox * c - oy * s  # R(θ_l) o, world frame
    ry = ox * s + oy * c
    x_f = pl[..., 0] + rx  # Eq. (3.1), p^f = p_l + R(θ_l) o
    y_f = pl[..., 1] + ry
    xd = v * c - w * ry  # Eq. (3.1)
    yd = v * s + w * rx  # Eq. (3.1)
    xdd = a * c - v * w * s - alpha * ry - w**2 * rx  # time derivative of Eq. (3.1)
    ydd = a * s + v * w * c + alpha * rx - w**2 * ry
    speed2 = xd**2 + yd**2
    speed = np.sqrt(speed2)
    forward = (v - w * oy) >= 0.0
    sign = np.where(forward, 1.0, -1.0)
    at_rest = speed < rest_speed
    v_f = np.where(at_rest, 0.0, sign * speed)  # Eq. (3.2)
    theta_vel = np.arctan2(yd, xd) + np.where(forward, 0.0, np.pi)  # Eq. (3.3)
    theta_rest = pl[..., 2] - slot[..., 2]  # slot heading: θ_ls = θ^d
    theta_f = wrap_angle(np.where(at_rest, theta_rest, theta_vel))
    safe = np.where(at_rest, 1.0, speed2)
    w_f = np.where(at_rest, 0.0, (ydd * xd - xdd * yd) / safe)  # Eq. (3.2)
    pose = np.stack(np.broadcast_arrays(x_f, y_f, theta_f), axis=-1)
    return FeedForward(pose=pose, v=v_f, omega=w_f, at_rest=at_rest)


def achievable_heading(v_l: ArrayLike, w_l: ArrayLike, slot: ArrayLike) -> NDArray:
    """Heading of a follower on its slot relative to the leader, θ_s − θ_l (Sec. 3.2.1).

    ``atan2(ω_l o_x, v_l − ω_l o_y)``: 0 at β^d = ±π/2, −26.6° at (√8, 3π/4) and
    (3, π) for (v_l, ω_l) = (0.3, 0.05). Exact for constant leader velocities.

    Args:
        v_l: Leader linear velocity, shape (...) [m/s].
        w_l: Leader angular velocity, shape (...) [rad/s].
        slot: ``(d^d, β^d, ...)``, shape (..., ≥2).

    Returns:
        The heading offset θ_s − θ_l, shape (...) [rad].
    """
    ox, oy = slot_offset(slot)
    v_l = np.asarray(v_l, dtype=float)
    w_l = np.asarray(w_l, dtype=float)
    return np.arctan2(w_l * ox, v_l - w_l * oy)


def achievable_orientation_error(
    leader_pose: ArrayLike, follower_pose: ArrayLike, leader_vel: ArrayLike, slot: ArrayLike
) -> NDArray:
    """Orientation error against the achievable heading, ``wrap(−h − θ_ls)``.

    The thesis's ``e_θ = θ^d − θ_ls`` with θ^d replaced by the reachable relative
    orientation ``−h``, ``h`` from :func:`achievable_heading`.

    Args:
        leader_pose: Shape (..., 3) [m, m, rad].
        follower_pose: Shape (..., 3).
        leader_vel: Leader [v_l, omega_l], shape (..., 2).
        slot: Shape (..., ≥2).

    Returns:
        The error, shape (...) [rad].
    """
    vel = np.asarray(leader_vel, dtype=float)
    _, _, theta_ls, _ = formation_geometry(leader_pose, follower_pose)
    h = achievable_heading(vel[..., 0], vel[..., 1], slot)
    return wrap_angle(-h - theta_ls)
