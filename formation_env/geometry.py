"""Leader-follower formation geometry (thesis Sec. 3.2.1, 3.3, Fig. 3.2; SPEC §3).

For leader l and follower s::

    d_ls = ‖p_l − p_s‖
    β_ls = −θ_l + π + atan2(y_l − y_s, x_l − x_s)
    θ_ls = θ_l − θ_s
    γ_ls = θ_ls + β_ls

so the follower's desired position is ``p_l + d^d (cos(θ_l + β^d), sin(θ_l + β^d))``.
All functions broadcast over leading axes; angles are wrapped to (-π, π].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.kinematics import wrap_angle

__all__ = [
    "formation_errors",
    "formation_geometry",
    "pair_kinematics",
    "slot_position",
]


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
