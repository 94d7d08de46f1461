"""Tracking error of a follower against its virtual follower (Eq. 3.8).

Expressed in the follower's frame::

    e1 =  (x^f − x_s) cos θ_s + (y^f − y_s) sin θ_s
    e2 = −(x^f − x_s) sin θ_s + (y^f − y_s) cos θ_s
    e3 = wrap(θ^f − θ_s)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.kinematics import wrap_angle

__all__ = ["tracking_errors"]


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
