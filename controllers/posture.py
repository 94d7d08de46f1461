"""Posture stabilization toward a fixed pose: the fallback when the leader is at rest.

The thesis (remark after Eq. 3.6) only asks that the follower "switch to a similar
posture stabilization control routine" when ω^f is undefined (the virtual follower at
rest); it gives no law. This one is a smooth go-to-point law that may drive backward,
with the final heading aligned as the distance vanishes::

    ρ = ‖p^g − p_s‖,  α = wrap(atan2(y^g − y_s, x^g − x_s) − θ_s)
    α_h = α wrapped to (−π/2, π/2]            (the nearer of forward / backward)
    v = k_rho ρ cos α                          (negative when the goal is behind)
    ω = (1 − λ) k_alpha α_h + λ k_theta wrap(θ^g − θ_s),   λ = exp(−(ρ/ρ_0)²)

Smooth time-invariant laws cannot stabilize a unicycle's posture asymptotically
(Brockett); this one reaches the position and then the heading, which is what a
follower parked beside a parked leader needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.state import check_positive
from formation_env.kinematics import wrap_angle

__all__ = ["PostureGains", "posture_command"]


@dataclass(frozen=True, kw_only=True)
class PostureGains:
    """Gains of the posture-stabilization fallback.

    Attributes:
        k_rho: Distance gain [1/s].
        k_alpha: Bearing-to-goal gain [1/s].
        k_theta: Final-heading gain [1/s].
        rho_0: Distance scale of the heading blend [m].
    """

    k_rho: float = 0.5  # [1/s]
    k_alpha: float = 1.5  # [1/s]
    k_theta: float = 1.0  # [1/s]
    rho_0: float = 0.05  # [m]

    def __post_init__(self) -> None:
        check_positive(self, "k_rho", "k_alpha", "k_theta", "rho_0")


def posture_command(
    goal_pose: ArrayLike, follower_pose: ArrayLike, gains: PostureGains | None = None
) -> tuple[NDArray, NDArray]:
    """Command (v, ω) driving a unicycle to a goal pose.

    Args:
        goal_pose: Goal [x, y, theta], shape (..., 3), [m, m, rad].
        follower_pose: Current pose, shape (..., 3).
        gains: The law's gains; defaults when omitted.

    Returns:
        ``(v, omega)``, each shape (...) [m/s, rad/s].
    """
    g = PostureGains() if gains is None else gains
    pg = np.asarray(goal_pose, dtype=float)
    ps = np.asarray(follower_pose, dtype=float)
    dx = pg[..., 0] - ps[..., 0]
    dy = pg[..., 1] - ps[..., 1]
    rho = np.hypot(dx, dy)
    alpha = wrap_angle(np.arctan2(dy, dx) - ps[..., 2])
    alpha_h = alpha - np.pi * np.round(alpha / np.pi)  # nearer of forward / backward
    lam = np.exp(-((rho / g.rho_0) ** 2))
    v = g.k_rho * rho * np.cos(alpha)
    omega = (1.0 - lam) * g.k_alpha * alpha_h + lam * g.k_theta * wrap_angle(
        pg[..., 2] - ps[..., 2]
    )
    return v, omega
