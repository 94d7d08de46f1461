"""The leader state in one order, and the leader pose a measurement gives (thesis Sec. 4.2).

Every layer orders the leader's state the same way: the simulator's robot state, the
env's ``leader_state`` field (communicated), the estimator wrappers' ``leader_estimate``
field, the controllers' pair state and the filters' state vector::

    [x, y, θ, v, ω, a, α]     [m, m, rad, m/s, rad/s, m/s², rad/s²]

the pose first, then its first and second derivatives. The filters estimate the first
five entries (:data:`N_ESTIMATED`), so the communicated state, the estimate and the
filter state are prefixes of one vector and no permutation bridges them. Thesis Eq.
4.1 writes the filter state as ``[v, ω, x, y, θ]``; the equations do not depend on the
order, and this one is the simulator's.

Read entries by name (``state[..., THETA]``, ``state[..., POSE]``), never by number.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.kinematics import wrap_angle

__all__ = [
    "ACCEL",
    "ACCELERATION",
    "ALPHA",
    "N_ESTIMATED",
    "OMEGA",
    "POSE",
    "THETA",
    "VELOCITY",
    "V",
    "X",
    "Y",
    "leader_pose_from_measurement",
]

X, Y, THETA, V, OMEGA, ACCEL, ALPHA = range(7)
#: Slices of the pose [x, y, θ], the velocities [v, ω] and the accelerations [a, α].
POSE = slice(X, THETA + 1)
VELOCITY = slice(V, OMEGA + 1)
ACCELERATION = slice(ACCEL, ALPHA + 1)
#: Length of the estimated state [x, y, θ, v, ω] (the filters, ``leader_estimate``).
N_ESTIMATED = OMEGA + 1


def leader_pose_from_measurement(z: ArrayLike, follower_pose: ArrayLike) -> NDArray:
    """The leader pose a measurement (Eq. 4.2) gives, seen from a follower pose.

    Inverts Eq. 4.2 without noise: ``x_l = x_f + d cos(θ_f + φ)``,
    ``y_l = y_f + d sin(θ_f + φ)``, ``θ_l = θ_f + Δθ``.

    Args:
        z: Measurements [d, φ, Δθ] (range, bearing in the follower frame, θ_l − θ_f),
            shape (..., 3), [m, rad, rad].
        follower_pose: The measuring follower's pose [x_f, y_f, θ_f], shape (..., 3),
            [m, m, rad] (the measured one where that is all a follower knows).

    Returns:
        Leader poses [x, y, θ], shape (..., 3), θ wrapped to (-π, π].
    """
    z = np.asarray(z, dtype=float)
    pose = np.asarray(follower_pose, dtype=float)
    ang = pose[..., 2] + z[..., 1]
    return np.stack(
        [
            pose[..., 0] + z[..., 0] * np.cos(ang),
            pose[..., 1] + z[..., 0] * np.sin(ang),
            wrap_angle(pose[..., 2] + z[..., 2]),
        ],
        -1,
    )
