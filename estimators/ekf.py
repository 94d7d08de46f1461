"""Batched extended Kalman filter (thesis Sec. 4.3, App. A "EKF").

filterpy's ``ExtendedKalmanFilter`` runs one filter per object with Python-level
calls; this is the same algorithm over leading batch axes (it is tested equal to
filterpy's to 1e-9), with the Joseph-form covariance update and a symmetrized P.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from estimators._base import KalmanFilterBase
from estimators.gaussian import Gaussian
from estimators.linalg import floor_eigenvalues, symmetrize

__all__ = ["EKF"]


class EKF(KalmanFilterBase):
    """Extended Kalman filter.

    Predict: ``x⁻ = f(x)``, ``P⁻ = G P Gᵀ + Q(x)``. Update: ``S = H P⁻ Hᵀ + R``,
    ``K = P⁻ Hᵀ S⁻¹``, ``x = x⁻ + K wrap(z − h(x⁻))``,
    ``P = (I − KH) P⁻ (I − KH)ᵀ + K R Kᵀ`` (Joseph form), symmetrized (and, should
    it be numerically singular, its eigenvalues floored).
    """

    name = "ekf"

    def _predict(self, b: Gaussian) -> Gaussian:
        mdl, dt = self.model, self.dt
        G = mdl.F_jac(b.mean, dt)
        x = mdl.fx(b.mean, dt)
        P = G @ b.cov @ np.swapaxes(G, -1, -2) + mdl.Q(b.mean, dt)  # App. A: Σ̂ = G Σ Gᵀ + R
        return Gaussian(x, symmetrize(P))

    def _update(self, b: Gaussian, z: NDArray, aux: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        mdl = self.model
        n = mdl.dim_x
        H = mdl.H_jac(b.mean, aux)
        HT = np.swapaxes(H, -1, -2)
        PHT = b.cov @ HT
        S = H @ PHT + mdl.R
        K = self._gain(PHT, S)  # App. A: M = Σ̂ Hᵀ (H Σ̂ Hᵀ + Q)⁻¹
        nu = mdl.z_residual(z, mdl.hx(b.mean, aux))
        x = mdl.x_wrap(b.mean + np.einsum("...ij,...j->...i", K, nu))
        I_KH = np.eye(n) - K @ H
        P = I_KH @ b.cov @ np.swapaxes(I_KH, -1, -2) + K @ mdl.R @ np.swapaxes(K, -1, -2)
        return Gaussian(x, floor_eigenvalues(symmetrize(P))), nu, S  # PD even if singular
