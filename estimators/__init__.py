"""Bayesian estimators of the leader state (thesis Ch. 4).

One shape for every filter::

    f = estimators.make_filter("srukf", dt=0.5)          # tuned noise by default
    b = f.initial_belief(mean, cov)                      # (..., 5), (..., 5, 5)
    b = f.predict(b)
    b = f.update(b, z, follower_pose)                    # z (..., 3) or None

State order ``[v, ω, x, y, θ]``; measurement ``[range, bearing (follower frame),
θ − θ_f]``. Filters hold configuration only (the SPPF also its ``Generator``).

What is ours and what is filterpy's: filterpy's EKF, UKF, CKF and IMM run one filter
per object, so the batched EKF, UKF, CKF and IMM here are ours, tested equal to
filterpy's; filterpy has no CDKF, square-root filters or SPPF, so those are written
here too. ``backend="filterpy"`` selects filterpy's own EKF or UKF for one filter.

Observation wrappers (imported on first use): :class:`LeaderStateEstimator` for the
PettingZoo parallel env and :class:`VectorLeaderStateEstimator` for the vector env add
the ``leader_estimate`` and ``leader_estimate_var`` fields (see
:mod:`estimators.wrappers`).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from estimators._base import Innovation, KalmanFilterBase
from estimators.cdkf import CDKF
from estimators.ekf import EKF
from estimators.gaussian import Gaussian
from estimators.imm import IMM, IMMBelief
from estimators.models import NOISE_PRESETS, LeaderNoise, StateSpaceModel, leader_model
from estimators.sppf import SPPF, ParticleBelief
from estimators.srukf import SRCDKF, SRUKF
from estimators.ukf import CKF, UKF

__all__ = [
    "CDKF",
    "CKF",
    "EKF",
    "FILTERS",
    "IMM",
    "NOISE_PRESETS",
    "SPPF",
    "SRCDKF",
    "SRUKF",
    "UKF",
    "Gaussian",
    "IMMBelief",
    "Innovation",
    "LeaderNoise",
    "LeaderStateEstimator",
    "ParticleBelief",
    "StateSpaceModel",
    "VectorLeaderStateEstimator",
    "leader_model",
    "make_filter",
]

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


def _noise(noise: LeaderNoise | str) -> LeaderNoise:
    if isinstance(noise, LeaderNoise):
        return noise
    if noise not in NOISE_PRESETS:
        raise ValueError(
            f"noise must be a LeaderNoise or one of {sorted(NOISE_PRESETS)}, got {noise!r}"
        )
    return NOISE_PRESETS[noise]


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
    nz = _noise(noise)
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


def __getattr__(name: str) -> Any:
    # the wrappers import PettingZoo/Gymnasium: load them only when asked for
    if name in ("LeaderStateEstimator", "VectorLeaderStateEstimator"):
        from estimators import wrappers

        return getattr(wrappers, name)
    raise AttributeError(f"module 'estimators' has no attribute {name!r}")
