"""Batched unicycle kinematics of the Pioneer 3-AT (thesis Sec. 2.1, 3.1.1).

One implementation serves the simulator, the controllers and the estimators: each law
is a scalar ``numba`` function (:func:`arc_step`, :func:`scale_command`,
:func:`limit_step`) that the simulator's fused kernel calls directly, exposed here to
numpy callers as generalized ufuncs that broadcast over arbitrary leading batch axes.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "arc_step",
    "limit_acceleration",
    "limit_step",
    "scale_command",
    "scale_velocity",
    "unicycle_step",
    "wrap_angle",
]

#: Below this |ω·dt/2| [rad] the arc's chord factor sin(h)/h uses its series.
_SMALL_TURN = 1e-8


def wrap_angle(angle: ArrayLike) -> NDArray[np.floating]:
    """Wrap angles to (-π, π]: the one angle wrap of the project.

    The simulator, the controllers, the estimators' residuals and the baselines' errors
    all wrap through this function (or :func:`wrap_scalar`, its compiled twin, the same
    expression), so an angle reads the same everywhere; +π stays +π, −π becomes +π.

    >>> import numpy as np
    >>> wrap_angle([3 * np.pi / 2, -np.pi, np.pi, 0.25]).round(4).tolist()
    [-1.5708, 3.1416, 3.1416, 0.25]

    Args:
        angle: Angles of any shape [rad].

    Returns:
        The same angles in (-π, π] [rad].
    """
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


@nb.njit(cache=True)
def wrap_scalar(a: float) -> float:
    """:func:`wrap_angle` of one angle, for compiled code."""
    return math.pi - ((math.pi - a) % (2.0 * math.pi))


@nb.njit(cache=True)
def arc_step(x: float, y: float, theta: float, v: float, w: float, dt: float) -> tuple:
    """Exact unicycle step of one robot: ``(x', y', θ')`` (Eq. 2.1).

    The robot moves along the chord ``v dt sin(h)/h`` at the mid-arc heading θ + h,
    h = ω dt / 2, which is the arc of radius v/ω exactly; sin(h)/h is taken from its
    series below |h| = 1e-8, so there is no branch on ω = 0 and no division by zero.
    """
    h = 0.5 * w * dt
    sinc = 1.0 - h * h / 6.0 if abs(h) < _SMALL_TURN else math.sin(h) / h
    chord = v * dt * sinc
    mid = theta + h
    return x + chord * math.cos(mid), y + chord * math.sin(mid), wrap_scalar(theta + w * dt)


@nb.njit(cache=True)
def scale_command(v: float, w: float, v_max: float, w_max: float) -> tuple:
    """Curvature-keeping scaling of one command (Sec. 3.1.1): ``(v/Λ, ω/Λ)``,
    ``Λ = max(|v|/v_max, |ω|/ω_max, 1)``."""
    lam = max(abs(v) / v_max, abs(w) / w_max, 1.0)
    return v / lam, w / lam


@nb.njit(cache=True)
def limit_step(
    v: float, w: float, v_cmd: float, w_cmd: float, a_max: float, alpha_max: float, dt: float
) -> tuple:
    """One step toward the command, by at most ``a_max dt`` and ``α_max dt``."""
    dv = min(max(v_cmd - v, -a_max * dt), a_max * dt)
    dw = min(max(w_cmd - w, -alpha_max * dt), alpha_max * dt)
    return v + dv, w + dw


@nb.guvectorize(
    ["void(float64[:], float64, float64, float64, float64[:])"], "(n),(),(),()->(n)", cache=True
)
def _unicycle_gu(pose, v, w, dt, out):
    out[0], out[1], out[2] = arc_step(pose[0], pose[1], pose[2], v, w, dt)


@nb.guvectorize(
    ["void(float64, float64, float64, float64, float64[:], float64[:])"],
    "(),(),(),()->(),()",
    cache=True,
)
def _scale_gu(v, w, v_max, w_max, vs, ws):
    vs[0], ws[0] = scale_command(v, w, v_max, w_max)


@nb.guvectorize(
    ["void(float64, float64, float64, float64, float64, float64, float64, float64[:], float64[:])"],
    "(),(),(),(),(),(),()->(),()",
    cache=True,
)
def _limit_gu(v, w, v_cmd, w_cmd, a_max, alpha_max, dt, vn, wn):
    vn[0], wn[0] = limit_step(v, w, v_cmd, w_cmd, a_max, alpha_max, dt)


def _f64(*arrays: ArrayLike) -> list[NDArray[np.float64]]:
    return [np.asarray(a, dtype=np.float64) for a in arrays]


def unicycle_step(pose: ArrayLike, v: ArrayLike, omega: ArrayLike, dt: float) -> NDArray:
    """Integrate ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω exactly over one step (Eq. 2.1).

    A constant (v, ω) moves the robot along the arc of radius v/ω:
    ``x' = x + v/ω (sin(θ + ω dt) − sin θ)``, ``y' = y − v/ω (cos(θ + ω dt) − cos θ)``,
    written as a chord so that ω → 0 is the straight line (see :func:`arc_step`).

    Args:
        pose: Poses [x, y, theta], shape (..., 3), [m, m, rad].
        v: Linear velocities, shape (...) [m/s].
        omega: Angular velocities, shape (...) [rad/s].
        dt: Step length [s].

    Returns:
        New poses, shape (..., 3), heading wrapped to (-π, π].
    """
    pose, v, omega = _f64(pose, v, omega)
    return np.asarray(_unicycle_gu(pose, v, omega, float(dt)))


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
    v, omega = _f64(v, omega)
    vs, ws = _scale_gu(v, omega, float(v_max), float(w_max))
    return np.asarray(vs), np.asarray(ws)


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
    v, omega, v_cmd, w_cmd = _f64(v, omega, v_cmd, w_cmd)
    vn, wn = _limit_gu(v, omega, v_cmd, w_cmd, float(a_max), float(alpha_max), float(dt))
    return np.asarray(vn), np.asarray(wn)
