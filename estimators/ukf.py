"""Batched unscented and cubature Kalman filters (thesis Sec. 4.4.1, App. A "UKF").

filterpy's ``UnscentedKalmanFilter`` (with ``MerweScaledSigmaPoints``) and
``CubatureKalmanFilter`` handle one filter at a time; these are the same additive-noise
algorithms over leading batch axes, with angle-aware residuals and circular means in
place of filterpy's ``residual_x/residual_z/x_mean_fn/z_mean_fn`` hooks. Like
filterpy 2's UKF, the update redraws sigma points from the predicted (x⁻, P⁻).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from estimators._base import MerweScaling, SigmaPointFilter
from estimators.gaussian import Gaussian
from estimators.linalg import floor_eigenvalues, not_positive_definite, symmetrize
from estimators.models import StateSpaceModel
from estimators.sigma_points import (
    SigmaSet,
    cubature_set,
    outer_sum,
    points,
    unscented_transform,
)

__all__ = ["CKF", "UKF"]


class UKF(MerweScaling, SigmaPointFilter):
    """Unscented Kalman filter with scaled sigma points (α, β, κ).

    Predict: ``Y_i = f(X_i)``, ``x⁻ = Σ W^m_i Y_i``, ``P⁻ = Σ W^c_i ΔY_i ΔY_iᵀ + Q(x)``.
    Update: ``Z_i = h(X_i⁻)``, ``P_zz = Σ W^c ΔZ ΔZᵀ + R``, ``P_xz = Σ W^c ΔX ΔZᵀ``,
    ``K = P_xz P_zz⁻¹``, ``x = x⁻ + K ν``, ``P = P⁻ − K P_zz Kᵀ``; where that P is
    not positive definite (the points' angle residuals wrapped at long ``dt``), the
    sigma-point Joseph form ``Σ W^c (ΔX − K ΔZ)(ΔX − K ΔZ)ᵀ + K R Kᵀ``, and any P
    still not definite has its eigenvalues floored
    (:func:`estimators.linalg.floor_eigenvalues`).

    Args:
        model: State-space model.
        dt: Sampling period [s].
        alpha, beta, kappa: Scaling of the sigma points (App. A).
    """

    name = "ukf"

    def _predict(self, b: Gaussian) -> Gaussian:
        mdl, sp = self.model, self.sigma
        Y = mdl.fx(points(b.mean, np.linalg.cholesky(b.cov), sp), self.dt)
        x, P, _ = unscented_transform(
            Y, sp.Wm, sp.Wc, mdl.Q(b.mean, self.dt), angles=mdl.x_angles,
            mean_fn=mdl.x_mean_fn, residual_fn=mdl.residual_x_fn,
        )  # fmt: skip
        return Gaussian(x, symmetrize(P))

    def _update(self, b: Gaussian, z: NDArray, aux: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        mdl, sp = self.model, self.sigma
        X = points(b.mean, np.linalg.cholesky(b.cov), sp)
        Z = mdl.hx(X, aux[..., None, :])
        zhat, Pzz, Dz = unscented_transform(
            Z, sp.Wm, sp.Wc, mdl.R, angles=mdl.z_angles,
            mean_fn=mdl.z_mean_fn, residual_fn=mdl.residual_z_fn,
        )  # fmt: skip
        Dx = mdl.x_residual(X, b.mean[..., None, :])
        Pxz = outer_sum(sp.Wc, Dx, Dz)
        K = self._gain(Pxz, Pzz)
        nu = mdl.z_residual(z, zhat)
        x = mdl.x_wrap(b.mean + np.einsum("...ij,...j->...i", K, nu))
        P = symmetrize(b.cov - K @ Pzz @ np.swapaxes(K, -1, -2))
        bad = not_positive_definite(P)
        if bad is not None:
            # P⁻ − K P_zz Kᵀ assumes Σ W^c ΔX ΔXᵀ = P⁻, which fails where the points'
            # wrapped angle residuals span more than π (long dt): there take the
            # sigma-point Joseph form Σ W^c (ΔX − K ΔZ)(…)ᵀ + K R Kᵀ, which is PSD for
            # W^c ≥ 0, then floor the eigenvalues of whatever is still not definite
            E = Dx - np.einsum("...ij,...kj->...ki", K, Dz)
            KT = np.swapaxes(K, -1, -2)
            joseph = symmetrize(outer_sum(sp.Wc, E, E) + K @ mdl.R @ KT)
            P = floor_eigenvalues(np.where(bad[..., None, None], joseph, P))
        return Gaussian(x, P), nu, Pzz


class CKF(UKF):
    """Cubature Kalman filter (Arasaratnam & Haykin 2009; filterpy ``CubatureKalmanFilter``).

    The UKF recursion with the 2n spherical-radial points ``x̄ ± √n S_{:,i}``, weights
    1/(2n). Unlike filterpy's CKF, the update redraws the points from (x⁻, P⁻).
    """

    name = "ckf"

    def __init__(self, model: StateSpaceModel, dt: float) -> None:
        super().__init__(model, dt)

    def _make_set(self) -> SigmaSet:
        return cubature_set(self.model.dim_x)

    def _params_repr(self) -> str:
        return ""
