"""Tracking of the virtual follower: its error (Eq. 3.8) and the law controllers 1 and 2 share.

The error, expressed in the follower's frame::

    e1 =  (x^f − x_s) cos θ_s + (y^f − y_s) sin θ_s
    e2 = −(x^f − x_s) sin θ_s + (y^f − y_s) cos θ_s
    e3 = wrap(θ^f − θ_s)

Controllers 1 (Eq. 3.12) and 2 (Eq. 3.14) differ only in the e2 term of ω_s::

    v_s = v^f cos e3 + k1 e1
    ω_s = ω^f + (e2 term) + k3 e3,       k1 = k3 = 2 c1 √(v^f² + ω^f²)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.feedforward import REST_SPEED, feedforward
from controllers.posture import PostureGains, posture_command
from controllers.state import PairState
from formation_env.kinematics import wrap_angle

__all__ = ["TrackingGains", "track_virtual_follower", "tracking_errors"]


@dataclass(frozen=True, kw_only=True)
class TrackingGains:
    """The gains controllers 1 and 2 share (thesis values, Secs. 3.2.2–3.2.3).

    Attributes:
        c1: Damping coefficient in (0, 1) of ``k1 = k3 = 2 c1 √(v^f² + ω^f²)``.
        rest_speed: |v^f| [m/s] below which the posture fallback
            (:mod:`controllers.posture`) takes over.
        posture: Gains of that fallback.
    """

    c1: float = 0.9
    rest_speed: float = REST_SPEED  # [m/s]
    posture: PostureGains = field(default_factory=PostureGains)

    def __post_init__(self) -> None:
        cls = type(self).__name__
        if not 0.0 < self.c1 < 1.0:
            raise ValueError(f"{cls}.c1 must be in (0, 1), got {self.c1!r}")
        if not self.rest_speed > 0.0:
            raise ValueError(f"{cls}.rest_speed must be > 0 [m/s], got {self.rest_speed!r}")


def tracking_errors(desired_pose: ArrayLike, follower_pose: ArrayLike) -> NDArray:
    """Tracking errors (e1, e2, e3) in the follower frame (Eq. 3.8).

    Args:
        desired_pose: Virtual follower pose [x^f, y^f, theta^f], shape (..., 3),
            [m, m, rad].
        follower_pose: Follower pose [x_s, y_s, theta_s], shape (..., 3).

    Returns:
        ``(e1, e2, e3)`` stacked, shape (..., 3), [m, m, rad]; e3 in (-π, π].
    """
    pf = np.asarray(desired_pose, dtype=float)
    ps = np.asarray(follower_pose, dtype=float)
    dx = pf[..., 0] - ps[..., 0]
    dy = pf[..., 1] - ps[..., 1]
    c, s = np.cos(ps[..., 2]), np.sin(ps[..., 2])
    e1 = dx * c + dy * s  # Eq. (3.8)
    e2 = -dx * s + dy * c  # Eq. (3.8)
    e3 = wrap_angle(pf[..., 2] - ps[..., 2])  # Eq. (3.8)
    return np.stack([e1, e2, e3], axis=-1)


def track_virtual_follower(
    state: PairState,
    gains: TrackingGains,
    e2_term: Callable[[NDArray, NDArray, NDArray], NDArray],
) -> tuple[NDArray, NDArray]:
    """The tracking law of controllers 1 and 2 (Eqs. 3.12, 3.14) for a batch of pairs.

    Args:
        state: The pair state, batch shape (...).
        gains: The controller's gains.
        e2_term: ``(v^f, e2, e3) ->`` the controller's e2 term of ω_s [rad/s].

    Returns:
        ``(v, omega)``, each shape (...) [m/s, rad/s], before velocity scaling.
    """
    ff = feedforward(
        state.leader_pose,
        state.leader_vel,
        state.leader_acc,
        state.slot,
        rest_speed=gains.rest_speed,
    )
    e1, e2, e3 = np.moveaxis(tracking_errors(ff.pose, state.follower_pose), -1, 0)
    v_f, w_f = ff.v, ff.omega
    k1 = k3 = 2.0 * gains.c1 * np.sqrt(v_f**2 + w_f**2)  # Secs. 3.2.2–3.2.3 gain choice
    v = v_f * np.cos(e3) + k1 * e1  # Eqs. (3.12), (3.14)
    omega = w_f + e2_term(v_f, e2, e3) + k3 * e3  # Eqs. (3.12), (3.14)
    v_p, w_p = posture_command(ff.pose, state.follower_pose, gains.posture)
    return np.where(ff.at_rest, v_p, v), np.where(ff.at_rest, w_p, omega)
