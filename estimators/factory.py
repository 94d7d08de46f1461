"""The filter factory: a leader-state filter by name (thesis Ch. 4).

:func:`make_filter` builds every filter of :data:`FILTERS` from one noise preset or
:class:`~estimators.models.LeaderNoise`; the package and the observation wrappers
(:mod:`estimators.wrappers`) both import it from here, so neither imports the other.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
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

__all__ = [
    "FILTERS",
    "IMM_MODES",
    "IMM_SOJOURN",
    "INITIAL_STD",
    "LOST_STD",
    "initial_leader_belief",
    "make_filter",
]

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
            (``"ukf"``, ``"ekf"``, ``"cdkf"``, ``"ckf"``), ``mode_scales`` (per mode
            the factors on σ_a and σ_α, default :data:`IMM_MODES`), ``transition``
            (default: stay with p = exp(−dt / :data:`IMM_SOJOURN`)), ``mu0`` (imm).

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


#: The IMM's modes (:func:`make_filter`): per mode the factors (on σ_a, on σ_α) of the
#: chosen noise. At the tuned noise (σ_a 0.02 m/s², σ_α 2°/s²): a leader that holds its
#: speed and turn rate (σ 0.002 m/s², 0.05°/s²), one that changes its speed (0.02 m/s²,
#: 0.05°/s²), and two that change their turn rate slowly or fast (0.3°/s², 1.5°/s²).
#: On Tables 4.1–4.4's recordings (``python -m baselines.estimators``) this is ω RMS
#: ≈ 0.013 rad/s against the single tuned model's 0.021, with the NEES inside χ²₅'s
#: interval; a mode that only scales both σ up (the classic manoeuvre mode) does worse
#: than the single model, because at the tuned noise the quiet leader is the common case.
IMM_MODES: tuple[tuple[float, float], ...] = ((0.1, 0.025), (1.0, 0.025), (1.0, 0.15), (1.0, 0.75))
#: Mean time the IMM's leader stays in one mode [s]: the default transition matrix
#: keeps the mode over a step dt with p = exp(−dt / IMM_SOJOURN) (0.990 at dt = 0.5 s,
#: 0.998 at 0.1 s), the rest spread evenly over the other modes.
IMM_SOJOURN = 50.0  # [s]


def _make_imm(
    noise: LeaderNoise,
    dt: float,
    model: StateSpaceModel | None,
    *,
    mode_filter: str = "ukf",
    mode_scales: Sequence[tuple[float, float]] = IMM_MODES,
    transition: ArrayLike | None = None,
    mu0: ArrayLike | None = None,
    **params: Any,
) -> IMM:
    if model is not None:
        raise ValueError("make_filter('imm') builds its modes from noise; model is not supported")
    if mode_filter not in ("ukf", "ekf", "cdkf", "ckf"):
        raise ValueError(f"mode_filter must be 'ukf', 'ekf', 'cdkf' or 'ckf', got {mode_filter!r}")
    scales = np.asarray(mode_scales, dtype=float)
    if scales.ndim != 2 or scales.shape[0] < 2 or scales.shape[1] != 2:
        raise ValueError(
            f"mode_scales must be two or more (accel, alpha) factor pairs, got {mode_scales!r}"
        )
    if not (np.isfinite(scales).all() and (scales > 0).all()):
        raise ValueError(f"mode_scales must be finite factors > 0, got {mode_scales!r}")
    M = scales.shape[0]
    if transition is None:
        stay = float(np.exp(-dt / IMM_SOJOURN))
        transition = np.full((M, M), (1.0 - stay) / (M - 1))
        np.fill_diagonal(transition, stay)
    cls = _KALMAN[mode_filter]
    modes = [
        cls(
            leader_model(
                dataclasses.replace(
                    noise, accel_std=noise.accel_std * ka, alpha_std=noise.alpha_std * kw
                )
            ),
            dt,
            **params,
        )
        for ka, kw in scales
    ]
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
