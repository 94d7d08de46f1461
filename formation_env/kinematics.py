"""Batched unicycle kinematics of the Pioneer 3-AT (thesis Sec. 2.1, 3.1.1).

One implementation serves the simulator, the controllers and the estimators. Every
function works over arbitrary leading batch axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["limit_acceleration", "scale_velocity", "unicycle_step", "wrap_angle"]

#: Below this |ω·dt| [rad] the arc is integrated as a straight line (series form).
_SMALL_TURN = 1e-6


def wrap_angle(angle: ArrayLike) -> NDArray[np.floating]:
    """Wrap angles to (-π, π].

    Args:
        angle: Angles of any shape [rad].

    Returns:
        The same angles in (-π, π] [rad].
    """
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def unicycle_step(pose: ArrayLike, v: ArrayLike, omega: ArrayLike, dt: float) -> NDArray:
    """Integrate ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω exactly over one step (Eq. 2.1).

    A constant (v, ω) moves the robot along the arc of radius v/ω:
    ``x' = x + v/ω (sin(θ + ω dt) − sin θ)``, ``y' = y − v/ω (cos(θ + ω dt) − cos θ)``.
    For |ω dt| < 1e-6 the straight-line limit is used, written with sinc so there is
    no branch and no division by zero.

    Args:
        pose: Poses [x, y, theta], shape (..., 3), [m, m, rad].
        v: Linear velocities, shape (...) [m/s].
        omega: Angular velocities, shape (...) [rad/s].
        dt: Step length [s].

    Returns:
        New poses, shape (..., 3), heading wrapped to (-π, π].
    """
    pose = np.asarray(pose, dtype=float)
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    theta = pose[..., 2]
    half = 0.5 * omega * dt
    # chord length v dt sinc(ω dt / 2) along the mid-arc heading θ + ω dt / 2
    chord = v * dt * np.sinc(half / np.pi)
    mid = theta + half
    out = np.empty(np.broadcast_shapes(pose.shape, (*v.shape, 3), (*omega.shape, 3)))
    out[..., 0] = pose[..., 0] + chord * np.cos(mid)
    out[..., 1] = pose[..., 1] + chord * np.sin(mid)
    out[..., 2] = wrap_angle(theta + omega * dt)
    return out


def scale_velocity(
    v: ArrayLike, omega: ArrayLike, v_max: float, w_max: float
) -> tuple[NDArray, NDArray]:
    """Scale a command into the limits while keeping its curvature (Sec. 3.1.1).

    ``Λ = max(|v|/v_max, |ω|/ω_max, 1)``, ``v_s = v/Λ``, ``ω_s = ω/Λ``.

    Args:
        v: Commanded linear velocity, shape (...) [m/s].
        omega: Commanded angular velocity, shape (...) [rad/s].
        v_max: Linear velocity limit [m/s].
        w_max: Angular velocity limit [rad/s].

    Returns:
        ``(v_s, omega_s)`` with ``|v_s| ≤ v_max``, ``|ω_s| ≤ ω_max`` and ω_s/v_s = ω/v.
    """
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    lam = np.maximum(np.maximum(np.abs(v) / v_max, np.abs(omega) / w_max), 1.0)
    return v / lam, omega / lam


def limit_acceleration(
    v: ArrayLike,
    omega: ArrayLike,
    v_cmd: ArrayLike,
    w_cmd: ArrayLike,
    a_max: float,
    alpha_max: float,
    dt: float,
) -> tuple[NDArray, NDArray]:
    """Move the applied velocities toward the command by at most a_max·dt, α_max·dt.

    Args:
        v, omega: Current applied velocities, shape (...) [m/s, rad/s].
        v_cmd, w_cmd: Commanded (already scaled) velocities, shape (...).
        a_max: Linear acceleration limit [m/s²].
        alpha_max: Angular acceleration limit [rad/s²].
        dt: Step length [s].

    Returns:
        ``(v_new, omega_new)``.
    """
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    dv = np.clip(np.asarray(v_cmd, dtype=float) - v, -a_max * dt, a_max * dt)
    dw = np.clip(np.asarray(w_cmd, dtype=float) - omega, -alpha_max * dt, alpha_max * dt)
    return v + dv, omega + dw
