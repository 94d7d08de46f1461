"""Compiled SRUKF steps of the leader model (Eqs. 4.1–4.2), for every batch size.

A single env runs one filter per follower, five per call. There the numpy path of
:class:`estimators.srukf.SRUKF` is per-call overhead: about a hundred small array
operations (two batched QRs among them) on arrays of a few dozen numbers each. These
``numba`` loops run the filters one by one, calling the same scalar functions the numpy
path reaches through generalized ufuncs, so nothing is written twice:

* the model: :func:`estimators.models.leader_motion` (Eq. 4.1),
  :func:`estimators.models.leader_measurement` (Eq. 4.2) and
  :func:`estimators.models.noise_map_into` (``L_Q = W diag(σ_a, σ_α)``);
* the moments: :func:`estimators.sigma_points.points_into` and
  :func:`estimators.sigma_points.unscented_transform_into` (mean, residuals and the
  square-root covariance by :func:`estimators.linalg.tria_into`, with a
  :func:`estimators.linalg.cholupdate_into` downdate when ``W^c_0 < 0``).

:func:`srukf_predict` is the time update, :func:`srukf_update` the measurement update
with the posterior factor by the QR of ``[√W^c (ΔX − K ΔZ), K L_R]`` or by m rank-1
downdates of S⁻. :class:`estimators.srukf.SRUKF` takes them (``kernel="auto"``) for an
:class:`estimators.models.LeaderModel`, whose equations are these; any other model
takes the numpy path.
Measured here (predict + update, µs per filter): 5 filters 76 numpy vs 9.2 compiled,
125: 18.7 vs 5.9, 1024: 10.7 vs 3.1, 4096: 8.5 vs 3.5. ``cache=True`` compiles once per
machine.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

from estimators.linalg import cholupdate_into
from estimators.models import leader_measurement, leader_motion, noise_map_into
from estimators.sigma_points import (
    points_into,
    residuals_into,
    sqrt_moments_into,
    unscented_transform_into,
    wrap_residual,
)
from formation_env.kinematics import wrap_scalar
from formation_env.leader_state import OMEGA, THETA, V, X, Y

__all__ = ["srukf_predict", "srukf_update"]

_N, _M = 5, 3  # state and measurement dimensions of the leader model
#: Angular entries of the leader state (θ) and of the measurement (φ, Δθ).
_X_ANGLE = np.array([False, False, True, False, False])
_Z_ANGLE = np.array([False, True, True])


@nb.njit(cache=True)
def _matmul_into(A: NDArray, B: NDArray, out: NDArray) -> None:
    """``out = A B``, written out: the matrices are at most 5 × 5."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            acc = 0.0
            for t in range(A.shape[1]):
                acc += A[i, t] * B[t, j]
            out[i, j] = acc


@nb.njit(cache=True)
def srukf_predict(
    mean: NDArray,
    chol: NDArray,
    dt: float,
    c: float,
    Wm: NDArray,
    Wc: NDArray,
    accel_std: float,
    alpha_std: float,
) -> tuple[NDArray, NDArray, NDArray, bool]:
    """SRUKF time update of B leader filters (Eq. 4.1, additive process noise).

    Args:
        mean: Posterior means [x, y, θ, v, ω], shape (B, 5).
        chol: Lower Cholesky factors of their covariances, shape (B, 5, 5).
        dt: Sampling period [s].
        c, Wm, Wc: Spread and weights (11,) of the scaled sigma-point set.
        accel_std, alpha_std: σ of p_v [m/s²] and p_ω [rad/s²].

    Returns:
        ``(mean⁻ (B, 5), S⁻ (B, 5, 5), P⁻ = S⁻S⁻ᵀ (B, 5, 5), ok)``; ``ok`` False if a
        Cholesky downdate failed.
    """
    B = mean.shape[0]
    k = 2 * _N + 1
    x_out = np.empty((B, _N))
    S_out = np.empty((B, _N, _N))
    P_out = np.empty((B, _N, _N))
    P = np.empty((k, _N))  # the sigma points
    D = np.empty((k, _N))
    L = np.empty((_N, 2))
    ok = True
    for b in range(B):
        points_into(mean[b], chol[b], c, P)
        for i in range(k):  # Eq. (4.1) with p = 0, in place
            P[i, X], P[i, Y], P[i, THETA] = leader_motion(
                P[i, V], P[i, OMEGA], P[i, X], P[i, Y], P[i, THETA], dt
            )
        noise_map_into(mean[b, THETA], dt, L)  # L_Q = W(x̄) diag(σ_a, σ_α), at the prior mean
        for j in range(_N):
            L[j, 0] *= accel_std
            L[j, 1] *= alpha_std
        ok &= unscented_transform_into(P, Wm, Wc, L, _X_ANGLE, True, x_out[b], D, S_out[b])
        _matmul_into(S_out[b], S_out[b].T, P_out[b])
    return x_out, S_out, P_out, ok


@nb.njit(cache=True)
def _gain(Pxz: NDArray, Pzz: NDArray, out: NDArray) -> None:
    """``out = P_xz P_zz⁻¹`` as the numpy path's gain: ``solve(P_zz, P_xzᵀ)ᵀ``, by
    Gaussian elimination with partial pivoting (LAPACK's gesv)."""
    m = Pzz.shape[0]
    n = Pxz.shape[0]
    a = Pzz.copy()
    rhs = Pxz.T.copy()
    for col in range(m):
        piv = col
        for r in range(col + 1, m):
            if abs(a[r, col]) > abs(a[piv, col]):
                piv = r
        if piv != col:
            for t in range(m):
                a[col, t], a[piv, t] = a[piv, t], a[col, t]
            for t in range(n):
                rhs[col, t], rhs[piv, t] = rhs[piv, t], rhs[col, t]
        for r in range(col + 1, m):
            f = a[r, col] / a[col, col]
            for t in range(col, m):
                a[r, t] -= f * a[col, t]
            for t in range(n):
                rhs[r, t] -= f * rhs[col, t]
    for col in range(m - 1, -1, -1):
        for t in range(n):
            acc = rhs[col, t]
            for s in range(col + 1, m):
                acc -= a[col, s] * rhs[s, t]
            rhs[col, t] = acc / a[col, col]
    for i in range(n):
        for j in range(m):
            out[i, j] = rhs[j, i]


@nb.njit(cache=True)
def srukf_update(
    mean: NDArray,
    chol: NDArray,
    cov: NDArray,
    z: NDArray,
    pose: NDArray,
    mask: NDArray,
    c: float,
    Wm: NDArray,
    Wc: NDArray,
    R_sqrt: NDArray,
    qr_posterior: bool,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, bool]:
    """SRUKF measurement update of B leader filters (Eq. 4.2).

    Args:
        mean, chol, cov: Prior means (B, 5), lower factors and covariances (B, 5, 5).
        z: Measurements [range, bearing, θ − θ_f], shape (B, 3) [m, rad, rad].
        pose: Follower poses [x_f, y_f, θ_f], shape (B, 3) [m, m, rad].
        mask: Which filters take their measurement, shape (B,); the others keep the
            prior (their ν, P_zz and posterior are computed all the same, as on the
            numpy path).
        c, Wm, Wc: The sigma-point set.
        R_sqrt: Factor of the measurement covariance, shape (3, 3).
        qr_posterior: The posterior factor by one QR (True) or by downdates.

    Returns:
        ``(mean (B, 5), S (B, 5, 5), P (B, 5, 5), ν (B, 3), P_zz (B, 3, 3), ok)``.
    """
    B = mean.shape[0]
    k = 2 * _N + 1
    x_out = np.empty((B, _N))
    S_out = np.empty((B, _N, _N))
    P_out = np.empty((B, _N, _N))
    nu_out = np.empty((B, _M))
    Pzz_out = np.empty((B, _M, _M))
    P = np.empty((k, _N))  # the sigma points
    Z = np.empty((k, _M))
    Dx = np.empty((k, _N))
    Dz = np.empty((k, _M))
    zhat = np.empty(_M)
    Sz = np.empty((_M, _M))
    Pxz = np.empty((_N, _M))
    K = np.empty((_N, _M))
    KL = np.empty((_N, _M))
    tmp = np.empty(_N)
    ok = True
    for b in range(B):
        mb = mean[b]
        points_into(mb, chol[b], c, P)
        xf, yf, thf = pose[b, 0], pose[b, 1], pose[b, 2]
        for i in range(k):  # Eq. (4.2)
            Z[i, 0], Z[i, 1], Z[i, 2] = leader_measurement(
                P[i, X], P[i, Y], P[i, THETA], xf, yf, thf
            )
        ok &= unscented_transform_into(Z, Wm, Wc, R_sqrt, _Z_ANGLE, True, zhat, Dz, Sz)
        residuals_into(P, mb, _X_ANGLE, Dx)
        for j in range(_N):  # P_xz = Σ W^c_i ΔX_i ΔZ_iᵀ
            for t in range(_M):
                acc = 0.0
                for i in range(k):
                    acc += Dx[i, j] * Wc[i] * Dz[i, t]
                Pxz[j, t] = acc
        Pzz = Pzz_out[b]
        _matmul_into(Sz, Sz.T, Pzz)
        _gain(Pxz, Pzz, K)
        nu = nu_out[b]
        for t in range(_M):
            nu[t] = z[b, t] - zhat[t]
            if _Z_ANGLE[t]:
                nu[t] = wrap_residual(nu[t])
        xb = x_out[b]
        for j in range(_N):
            acc = 0.0
            for t in range(_M):
                acc += K[j, t] * nu[t]
            xb[j] = mb[j] + acc
        xb[THETA] = wrap_scalar(xb[THETA])
        Sb = S_out[b]
        if qr_posterior:  # tria([√W^c (ΔX_i − K ΔZ_i), K L_R]), reusing Dx for the E_i
            for i in range(k):
                for j in range(_N):
                    acc = 0.0
                    for t in range(_M):
                        acc += K[j, t] * Dz[i, t]
                    Dx[i, j] -= acc
            _matmul_into(K, R_sqrt, KL)
            ok &= sqrt_moments_into(Dx, Wc, KL, Sb)
        else:  # S⁻ downdated by each column of U = K S_z
            Sb[:, :] = chol[b]
            for t in range(_M):
                for j in range(_N):
                    acc = 0.0
                    for s in range(_M):
                        acc += K[j, s] * Sz[s, t]
                    tmp[j] = acc
                ok &= cholupdate_into(Sb, tmp, -1.0)
        if mask[b]:
            _matmul_into(Sb, Sb.T, P_out[b])
        else:  # not measured: the prior stays (its posterior was computed all the same)
            xb[:] = mb
            Sb[:, :] = chol[b]
            P_out[b] = cov[b]
    return x_out, S_out, P_out, nu_out, Pzz_out, ok
