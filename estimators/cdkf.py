"""Batched central difference Kalman filter (thesis Sec. 4.4.2, App. A "CDKF").

Written here: filterpy has no CDKF. This is Nørgaard's divided-difference filter in
van der Merwe's form (the thesis's reference [50]): sigma points ``x̄ ± h S_{:,i}``
with ``h = √3``, and covariances built from first- and second-order central
differences (Stirling interpolation) instead of weighted outer products.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from estimators._base import CentralDifferenceStep, SigmaPointFilter
from estimators.gaussian import Gaussian
from estimators.linalg import floor_eigenvalues, symmetrize
from estimators.sigma_points import points

__all__ = ["CDKF", "central_differences"]


def central_differences(Y: NDArray, h: float, residual: object) -> tuple[NDArray, NDArray, NDArray]:
    """Mean and divided-difference factors of propagated CDKF points.

    With ``Y_0`` the centre, ``D±_i = wrap(Y_{i(+L)} − Y_0)``:
    ``ȳ = Y_0 + Σ_i (D+_i + D−_i)/(2h²)``,
    ``A_i = (D+_i − D−_i)/(2h)`` (first order),
    ``B_i = √(h² − 1)/(2h²) (D+_i + D−_i)`` (second order), so that
    ``P_yy = Σ A_i A_iᵀ + Σ B_i B_iᵀ``.

    Args:
        Y: Points, shape (..., 2L+1, m).
        h: Central-difference step.
        residual: ``(a, b) -> a − b`` with angles wrapped.

    Returns:
        ``(ybar (..., m), A (..., L, m), B (..., L, m))``.
    """
    L = (Y.shape[-2] - 1) // 2
    Y0 = Y[..., :1, :]
    Dp = residual(Y[..., 1 : L + 1, :], Y0)  # type: ignore[operator]
    Dm = residual(Y[..., L + 1 :, :], Y0)  # type: ignore[operator]
    ybar = Y0[..., 0, :] + (Dp + Dm).sum(axis=-2) / (2.0 * h**2)
    A = (Dp - Dm) / (2.0 * h)
    B = np.sqrt(h**2 - 1.0) / (2.0 * h**2) * (Dp + Dm)
    return ybar, A, B


def _gram(A: NDArray) -> NDArray:
    """``Σ_i A_i A_iᵀ`` for rows A (..., L, m) -> (..., m, m)."""
    return np.swapaxes(A, -1, -2) @ A


class CDKF(CentralDifferenceStep, SigmaPointFilter):
    """Central difference Kalman filter.

    Predict: ``Y = f(X)``, ``P⁻ = Σ A Aᵀ + Σ B Bᵀ + Q(x)``. Update with points
    redrawn from (x⁻, P⁻): ``P_zz = Σ A_z A_zᵀ + Σ B_z B_zᵀ + R``,
    ``P_xz = S⁻ A_z`` (``S⁻`` the Cholesky factor of P⁻), ``K = P_xz P_zz⁻¹``,
    ``P = P⁻ − K P_zz Kᵀ`` (where not positive definite, its eigenvalues floored).

    Args:
        model: State-space model.
        dt: Sampling period [s].
        h: Central-difference step; √3 is optimal for Gaussian priors (App. A).
    """

    name = "cdkf"

    def _predict(self, b: Gaussian) -> Gaussian:
        mdl = self.model
        Y = mdl.fx(points(b.mean, np.linalg.cholesky(b.cov), self.sigma), self.dt)
        x, A, B = central_differences(Y, self.h, mdl.x_residual)
        x = mdl.x_wrap(x)
        return Gaussian(x, symmetrize(_gram(A) + _gram(B) + mdl.Q(b.mean, self.dt)))

    def _update(self, b: Gaussian, z: NDArray, aux: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        mdl = self.model
        S = np.linalg.cholesky(b.cov)
        Z = mdl.hx(points(b.mean, S, self.sigma), aux[..., None, :])
        zhat, Az, Bz = central_differences(Z, self.h, mdl.z_residual)
        Pzz = _gram(Az) + _gram(Bz) + mdl.R
        Pxz = S @ Az
        K = self._gain(Pxz, Pzz)
        nu = mdl.z_residual(z, zhat)
        x = mdl.x_wrap(b.mean + np.einsum("...ij,...j->...i", K, nu))
        P = b.cov - K @ Pzz @ np.swapaxes(K, -1, -2)
        return Gaussian(x, floor_eigenvalues(symmetrize(P))), nu, Pzz  # PD even if singular
