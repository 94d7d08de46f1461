"""Batched square-root UKF and CDKF (thesis Sec. 4.4.3; van der Merwe & Wan 2001).

Written here: filterpy has no square-root sigma-point filters. The belief carries the
lower Cholesky factor S of P, propagated by QR of the compound matrix
(:func:`estimators.linalg.tria`) and Cholesky rank-1 up/downdates
(:func:`estimators.linalg.cholupdate`); P itself is never re-factorized (it is only
formed, ``S Sᵀ``, for the reader). The SRUKF of the leader model has a second,
compiled path (:mod:`estimators.kernels`): the same scalar functions, no per-call numpy
overhead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from estimators._base import CentralDifferenceStep, MerweScaling, SigmaPointFilter
from estimators.cdkf import central_differences
from estimators.gaussian import Gaussian
from estimators.kernels import srukf_predict, srukf_update
from estimators.linalg import cholupdate, tria
from estimators.models import LeaderModel, LeaderNoise, StateSpaceModel
from estimators.sigma_points import (
    outer_sum,
    points,
    sqrt_moments,
    unscented_transform,
)

__all__ = ["SRCDKF", "SRUKF"]


def _T(a: NDArray) -> NDArray:
    return np.swapaxes(a, -1, -2)


def _with_cov(x: NDArray, S: NDArray) -> Gaussian:
    return Gaussian(x, S @ _T(S), S)


_DOWNDATE_FAILED = "cholupdate: the downdate would make the matrix not positive definite"


class _SquareRootBase(SigmaPointFilter):
    keeps_chol = True

    def _finish_update(
        self, b: Gaussian, z: NDArray, zhat: NDArray, Pxz: NDArray, Sz: NDArray
    ) -> tuple[Gaussian, NDArray, NDArray]:
        mdl = self.model
        assert b.chol is not None  # guaranteed by _check_belief
        Pzz = Sz @ _T(Sz)
        K = self._gain(Pxz, Pzz)  # K = P_xz (S_z S_zᵀ)⁻¹
        nu = mdl.z_residual(z, zhat)
        x = mdl.x_wrap(b.mean + np.einsum("...ij,...j->...i", K, nu))
        U = K @ Sz  # P = P⁻ − U Uᵀ: one rank-1 downdate per measurement dimension
        S = b.chol
        for j in range(U.shape[-1]):
            S = cholupdate(S, U[..., :, j], -1.0)
        return _with_cov(x, S), nu, Pzz


class SRUKF(MerweScaling, _SquareRootBase):
    """Square-root unscented Kalman filter (additive noise).

    Predict: ``S⁻ = cholupdate(tria([√W^c_1 ΔY_{1:2n}, L_Q]), ΔY_0, W^c_0)``
    (for ``W^c_0 ≥ 0`` the centre column ``√W^c_0 ΔY_0`` joins the QR instead).
    Update: ``S_z = cholupdate(tria([√W^c_1 ΔZ_{1:2n}, L_R]), ΔZ_0, W^c_0)``,
    ``K = P_xz S_z⁻ᵀ S_z⁻¹``, ``S = cholupdate(S⁻, K S_z, −1)`` column by column.
    Equal to :class:`estimators.ukf.UKF` to rounding.

    Args:
        model: State-space model.
        dt: Sampling period [s].
        alpha, beta, kappa: Scaling of the sigma points.
        posterior: ``"downdate"`` (van der Merwe & Wan: m rank-1 downdates of S⁻ by
            the columns of ``K S_z``; an update whose downdate rounding makes fail, a
            nearly singular posterior, is done the ``"qr"`` way) or ``"qr"``: one QR of
            ``[√W^c_i (ΔX_i − K ΔZ_i), K L_R]``, the square-root Joseph form (same P,
            cannot fail on a downdate, and cheaper for small batches).
        kernel: ``"auto"`` (the compiled :mod:`estimators.kernels` path for a
            :class:`~estimators.models.LeaderModel`: 2.4–8×
            faster at every batch size; numpy for any other model), ``"numpy"`` or
            ``"numba"`` (the leader model only). Both paths give the same beliefs to
            rounding.
    """

    name = "srukf"

    def __init__(
        self,
        model: StateSpaceModel,
        dt: float,
        *,
        posterior: str = "downdate",
        kernel: str = "auto",
        **scaling: float,
    ) -> None:
        if posterior not in ("downdate", "qr"):
            raise ValueError(f"posterior must be 'downdate' or 'qr', got {posterior!r}")
        if kernel not in ("auto", "numpy", "numba"):
            raise ValueError(f"kernel must be 'auto', 'numpy' or 'numba', got {kernel!r}")
        if kernel == "numba" and not isinstance(model, LeaderModel):
            raise ValueError(
                "kernel='numba' compiles the leader model of estimators.leader_model only; "
                "use kernel='auto' or 'numpy' for another model"
            )
        self.posterior = posterior
        self.kernel = kernel
        super().__init__(model, dt, **scaling)  # alpha, beta, kappa: MerweScaling
        #: The leader model's noise when the compiled steps run it, else None (numpy).
        self._compiled: LeaderNoise | None = None
        if isinstance(model, LeaderModel) and kernel != "numpy":
            self._compiled = model.noise

    def _params_repr(self) -> str:
        a, b, k = self.alpha, self.beta, self.kappa
        return (
            f"alpha={a}, beta={b}, kappa={k}, posterior={self.posterior!r}, kernel={self.kernel!r}"
        )

    def _predict_compiled(self, b: Gaussian) -> Gaussian:
        sp, q = self.sigma, self._compiled
        assert b.chol is not None and q is not None
        shape = b.mean.shape
        x, S, P, ok = srukf_predict(
            np.ascontiguousarray(b.mean.reshape(-1, 5)),
            np.ascontiguousarray(b.chol.reshape(-1, 5, 5)),
            self.dt, sp.c, sp.Wm, sp.Wc, q.accel_std, q.alpha_std,
        )  # fmt: skip
        if not ok:
            raise np.linalg.LinAlgError(_DOWNDATE_FAILED)
        return Gaussian(x.reshape(shape), P.reshape(*shape, 5), S.reshape(*shape, 5))

    def _update_masked(
        self, b: Gaussian, z: NDArray, aux: NDArray, m: NDArray
    ) -> tuple[Gaussian, NDArray, NDArray]:
        if self._compiled is None:
            return super()._update_masked(b, z, aux, m)
        sp = self.sigma
        assert b.chol is not None
        shape = b.mean.shape
        args = (
            np.ascontiguousarray(b.mean.reshape(-1, 5)),
            np.ascontiguousarray(b.chol.reshape(-1, 5, 5)),
            np.ascontiguousarray(b.cov.reshape(-1, 5, 5)),
            np.ascontiguousarray(z.reshape(-1, 3)),
            np.ascontiguousarray(aux.reshape(-1, 3)),
            np.ascontiguousarray(m.reshape(-1)),
            sp.c, sp.Wm, sp.Wc, np.ascontiguousarray(self.model.R_sqrt, dtype=float),
        )  # fmt: skip
        x, S, P, nu, Pzz, ok = srukf_update(*args, self.posterior == "qr")
        if not ok and self.posterior == "downdate":  # rounding broke a downdate: QR instead
            x, S, P, nu, Pzz, ok = srukf_update(*args, True)
        if not ok:
            raise np.linalg.LinAlgError(_DOWNDATE_FAILED)
        post = Gaussian(x.reshape(shape), P.reshape(*shape, 5), S.reshape(*shape, 5))
        return post, nu.reshape(*shape[:-1], 3), Pzz.reshape(*shape[:-1], 3, 3)

    def _moments(
        self,
        Y: NDArray,
        angles: tuple[int, ...],
        mean_fn: object,
        residual_fn: object,
        noise_sqrt: NDArray,
    ) -> tuple[NDArray, NDArray, NDArray]:
        """:func:`~estimators.sigma_points.unscented_transform` in square-root form."""
        sp = self.sigma
        return unscented_transform(
            Y, sp.Wm, sp.Wc, noise_sqrt, angles=angles, mean_fn=mean_fn,  # type: ignore[arg-type]
            residual_fn=residual_fn, square_root=True,  # type: ignore[arg-type]
        )  # fmt: skip

    def _predict(self, b: Gaussian) -> Gaussian:
        if self._compiled is not None:
            return self._predict_compiled(b)
        mdl, sp = self.model, self.sigma
        assert b.chol is not None
        Y = mdl.fx(points(b.mean, b.chol, sp), self.dt)
        x, S, _ = self._moments(
            Y, mdl.x_angles, mdl.x_mean_fn, mdl.residual_x_fn, mdl.Q_sqrt(b.mean, self.dt)
        )
        return _with_cov(x, S)

    def _update(self, b: Gaussian, z: NDArray, aux: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        mdl, sp = self.model, self.sigma
        assert b.chol is not None
        X = points(b.mean, b.chol, sp)
        Z = mdl.hx(X, aux[..., None, :])
        zhat, Sz, Dz = self._moments(Z, mdl.z_angles, mdl.z_mean_fn, mdl.residual_z_fn, mdl.R_sqrt)
        Dx = mdl.x_residual(X, b.mean[..., None, :])
        Pxz = outer_sum(sp.Wc, Dx, Dz)
        if self.posterior == "downdate":
            try:
                return self._finish_update(b, z, zhat, Pxz, Sz)
            except np.linalg.LinAlgError:
                pass  # rounding broke a downdate (a nearly singular posterior): QR instead
        Pzz = Sz @ _T(Sz)
        K = self._gain(Pxz, Pzz)
        nu = mdl.z_residual(z, zhat)
        x = mdl.x_wrap(b.mean + np.einsum("...ij,...j->...i", K, nu))
        E = Dx - np.einsum("...ij,...kj->...ki", K, Dz)  # ΔX_i − K ΔZ_i, (..., k, n)
        S = sqrt_moments(E, sp.Wc, K @ mdl.R_sqrt)  # the square-root Joseph form
        return _with_cov(x, S), nu, Pzz


class SRCDKF(CentralDifferenceStep, _SquareRootBase):
    """Square-root central difference Kalman filter.

    Predict: ``S⁻ = tria([A, B, L_Q])`` with the divided differences of
    :func:`estimators.cdkf.central_differences`. Update: ``S_z = tria([A_z, B_z, L_R])``,
    ``P_xz = S⁻ A_z``, ``K = P_xz (S_z S_zᵀ)⁻¹`` and
    ``S = tria([S⁻ − K A_zᵀ, K B_zᵀ, K L_R])`` (van der Merwe's SR-CDKF: a QR instead
    of the SRUKF's downdates). Equal to :class:`estimators.cdkf.CDKF` to rounding.

    Args:
        model: State-space model.
        dt: Sampling period [s].
        h: Central-difference step (√3).
    """

    name = "srcdkf"

    @staticmethod
    def _compound(A: NDArray, B: NDArray, noise_sqrt: NDArray) -> NDArray:
        cols = np.concatenate([_T(A), _T(B)], axis=-1)
        noise = np.broadcast_to(noise_sqrt, cols.shape[:-1] + noise_sqrt.shape[-1:])
        return tria(np.concatenate([cols, noise], axis=-1))

    def _predict(self, b: Gaussian) -> Gaussian:
        mdl = self.model
        assert b.chol is not None
        Y = mdl.fx(points(b.mean, b.chol, self.sigma), self.dt)
        x, A, B = central_differences(Y, self.h, mdl.x_residual)
        S = self._compound(A, B, mdl.Q_sqrt(b.mean, self.dt))
        return _with_cov(mdl.x_wrap(x), S)

    def _update(self, b: Gaussian, z: NDArray, aux: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        mdl = self.model
        S = b.chol
        assert S is not None
        Z = mdl.hx(points(b.mean, S, self.sigma), aux[..., None, :])
        zhat, Az, Bz = central_differences(Z, self.h, mdl.z_residual)
        Sz = self._compound(Az, Bz, mdl.R_sqrt)
        Pzz = Sz @ _T(Sz)
        K = self._gain(S @ Az, Pzz)  # P_xz = S⁻ A_z
        nu = mdl.z_residual(z, zhat)
        x = mdl.x_wrap(b.mean + np.einsum("...ij,...j->...i", K, nu))
        # P = (S⁻ − K A_zᵀ)(…)ᵀ + K B_zᵀ B_z Kᵀ + K R Kᵀ = P⁻ − K P_zz Kᵀ: one QR, no downdate
        KB = K @ _T(Bz)
        KR = K @ mdl.R_sqrt
        S_post = tria(np.concatenate([S - K @ _T(Az), KB, KR], axis=-1))
        return _with_cov(x, S_post), nu, Pzz
