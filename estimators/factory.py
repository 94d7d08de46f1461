"""The filter factory: a leader-state filter by name (thesis Ch. 4).

:func:`make_filter` builds every filter of :data:`FILTERS` from one noise preset or
:class:`~estimators.models.LeaderNoise`; the package and the observation wrappers
(:mod:`estimators.wrappers`) both import it from here, so neither imports the other.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators._base import KalmanFilterBase
from estimators.cdkf import CDKF
from estimators.ekf import EKF
from estimators.imm import IMM
from estimators.models import LeaderNoise, StateSpaceModel, leader_model, leader_noise
from estimators.sppf import SPPF
from estimators.srukf import SRCDKF, SRUKF
from estimators.ukf import CKF, UKF
from formation_env.leader_state import N_ESTIMATED, POSE, X, Y, leader_pose_from_measurement

__all__ = ["FILTERS", "INITIAL_STD", "LOST_STD", "initial_leader_belief", "make_filter"]

#: Initial σ of [x, y, θ, v, ω] when the leader is seen at the start; unseen, x and y
#: get :data:`LOST_STD` and the mean is the follower's own pose.
INITIAL_STD = np.array([0.3, 0.3, 0.2, 0.3, 0.2])  # [m, m, rad, m/s, rad/s]
LOST_STD = 10.0  # [m]

_KALMAN: dict[str, type[KalmanFilterBase]] = {
    "ekf": EKF,
    "ukf": UKF,
    "cdkf": CDKF,
    "srukf": SRUKF,
    "srcdkf": SRCDKF,
    "ckf": CKF,
}
#: Names accepted by :func:`make_filter`.
FILTERS: tuple[str, ...] = (*_KALMAN, "sppf", "imm")


def make_filter(
    name: str,
    dt: float = 0.5,
    *,
    noise: LeaderNoise | Literal["thesis", "tuned"] = "tuned",
    model: StateSpaceModel | None = None,
    backend: Literal["numpy", "filterpy"] = "numpy",
    **params: Any,
) -> Any:
    """Build a leader-state filter.

    Args:
        name: One of :data:`FILTERS`.
        dt: Sampling period [s] (thesis: 0.5).
        noise: ``"tuned"`` (σ 0.02 m/s², 2°/s², default), ``"thesis"`` (σ 0.003 m/s²,
            0.1°/s²) or an explicit :class:`LeaderNoise`.
        model: Another :class:`StateSpaceModel` instead of the leader model
            (``noise`` is then ignored); not for ``"imm"``.
        backend: ``"numpy"`` (batched, ours) or ``"filterpy"`` (one filterpy EKF/UKF).
        **params: Filter options: ``alpha, beta, kappa`` (ukf, srukf, sppf, imm),
            ``posterior`` (srukf: ``"downdate"`` or ``"qr"``), ``kernel`` (srukf:
            ``"auto"``, ``"numpy"``, ``"numba"``; see :class:`SRUKF`), ``h`` (cdkf, srcdkf),
            ``n_particles, rng, regularization, bandwidth`` (sppf); ``mode_filter``
            (``"ukf"``, ``"ekf"``, ``"cdkf"``, ``"ckf"``), ``maneuver_scale``,
            ``transition``, ``mu0`` (imm).

    Returns:
        A filter with ``initial_belief``, ``predict``, ``update``.

    Raises:
        ValueError: For an unknown ``name``, ``backend`` or ``noise``.
        TypeError: For an option the chosen filter does not take.
    """
    if name not in FILTERS:
        raise ValueError(f"name must be one of {list(FILTERS)}, got {name!r}")
    if backend not in ("numpy", "filterpy"):
        raise ValueError(f"backend must be 'numpy' or 'filterpy', got {backend!r}")
    nz = leader_noise(noise)
    mdl = model if model is not None else leader_model(nz)
    if backend == "filterpy":
        from estimators.filterpy_backend import FilterpyEKF, FilterpyUKF

        fp_cls = {"ekf": FilterpyEKF, "ukf": FilterpyUKF}.get(name)
        if fp_cls is None:
            raise ValueError(f"backend='filterpy' supports 'ekf' and 'ukf', got {name!r}")
        return fp_cls(mdl, dt, **params)
    if name in _KALMAN:
        return _KALMAN[name](mdl, dt, **params)
    if name == "sppf":
        return SPPF(mdl, dt, **params)
    return _make_imm(nz, dt, model, **params)


def _make_imm(
    noise: LeaderNoise,
    dt: float,
    model: StateSpaceModel | None,
    *,
    mode_filter: str = "ukf",
    maneuver_scale: float = 10.0,
    transition: ArrayLike = ((0.97, 0.03), (0.03, 0.97)),
    mu0: ArrayLike | None = None,
    **params: Any,
) -> IMM:
    if model is not None:
        raise ValueError("make_filter('imm') builds its modes from noise; model is not supported")
    if mode_filter not in ("ukf", "ekf", "cdkf", "ckf"):
        raise ValueError(f"mode_filter must be 'ukf', 'ekf', 'cdkf' or 'ckf', got {mode_filter!r}")
    if not (np.isfinite(maneuver_scale) and maneuver_scale > 1.0):
        raise ValueError(f"maneuver_scale must be > 1, got {maneuver_scale!r}")
    manoeuvre = LeaderNoise(
        accel_std=noise.accel_std * maneuver_scale,
        alpha_std=noise.alpha_std * maneuver_scale,
        range_std=noise.range_std,
        bearing_std=noise.bearing_std,
        orientation_std=noise.orientation_std,
    )
    cls = _KALMAN[mode_filter]
    modes = [cls(leader_model(noise), dt, **params), cls(leader_model(manoeuvre), dt, **params)]
    return IMM(modes, transition, mu0)


def initial_leader_belief(f: Any, z: NDArray, seen: NDArray, follower_pose: NDArray) -> Any:
    """Beliefs of filter ``f`` started from a first measurement (the wrappers' reset).

    The pose is the one the measurement gives (Eq. 4.2 inverted), v = ω = 0, with σ
    :data:`INITIAL_STD`; where the leader is not seen, the follower's own pose with
    σ_x = σ_y = :data:`LOST_STD`.

    Args:
        f: A filter of :func:`make_filter`.
        z: Measurements [d, φ, Δθ], shape (..., 3), [m, rad, rad].
        seen: Leader visible, shape (...).
        follower_pose: The followers' measured poses, shape (..., 3), [m, m, rad].

    Returns:
        ``f.initial_belief(mean (..., 5), cov (..., 5, 5))``, state [x, y, θ, v, ω].
    """
    p = leader_pose_from_measurement(z, follower_pose)
    mean = np.zeros((*z.shape[:-1], N_ESTIMATED))
    mean[..., POSE] = np.where(seen[..., None], p, follower_pose)
    sd = np.broadcast_to(INITIAL_STD, mean.shape).copy()
    xy = slice(X, Y + 1)
    sd[..., xy] = np.where(seen[..., None], sd[..., xy], LOST_STD)
    return f.initial_belief(mean, sd[..., :, None] * np.eye(N_ESTIMATED) * sd[..., None, :])
