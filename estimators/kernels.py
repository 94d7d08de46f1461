"""Compiled SRUKF steps of the leader model for small batches (the estimator wrappers).

A single env runs one filter per follower, five per call. There the numpy path of
:class:`estimators.srukf.SRUKF` is per-call overhead: about a hundred small array
operations (two batched QRs among them) on arrays of a few dozen numbers each. These
``numba`` loops do the same arithmetic filter by filter, in the same order of
operations, so the two paths agree to rounding (tests: 1e-10 on the same data):

* :func:`srukf_predict`: sigma points, Eq. 4.1, circular mean of θ, then
  ``S⁻ = tria([√W^c ΔY, L_Q(x̄)])`` (a Cholesky downdate by ΔY_0 when ``W^c_0 < 0``).
* :func:`srukf_update`: Eq. 4.2, ``S_z``, ``P_xz``, ``K = P_xz P_zz⁻¹``, and the posterior
  factor by the QR of ``[√W^c (ΔX − K ΔZ), K L_R]`` or by m rank-1 downdates of S⁻.

``tria`` is a Householder QR (the factor is unique once its diagonal is made positive,
as :func:`estimators.linalg.tria` does); ``cholupdate`` is the same Givens recursion as
:func:`estimators.linalg.cholupdate`. Only the leader model of
:func:`estimators.models.leader_model` is compiled (its Eqs. 4.1–4.2 are written out
below), and ``kernel="auto"`` takes it at every batch size; any other model takes the
numpy path, the one every model shares (``kernel="numpy"`` forces it). Measured here
(predict + update, µs per filter): 5 filters 76 numpy vs 9.2 compiled, 125: 18.7 vs
5.9, 1024: 10.7 vs 3.1, 4096: 8.5 vs 3.5. ``cache=True`` compiles once per machine.

:func:`cholesky_ok` is the full-covariance filters' definiteness test (a Cholesky
attempt per matrix, any n), about a microsecond per call where
``np.linalg.cholesky`` costs ten; :func:`innovations_ok` the updates' overflow test.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

from formation_env.kinematics import wrap_scalar

__all__ = ["cholesky_ok", "innovations_ok", "srukf_predict", "srukf_update"]

_TWO_PI = 2.0 * math.pi
_N, _M = 5, 3  # state and measurement dimensions of the leader model


@nb.njit(cache=True, inline="always")
def _wrap_residual(d: float) -> float:
    """``d − 2π round(d / 2π)``: the residual wrap of :mod:`estimators.models`."""
    return d - _TWO_PI * np.round(d / _TWO_PI)


@nb.njit(cache=True)
def _points(mean: NDArray, S: NDArray, c: float, X: NDArray) -> None:
    """Sigma points into X (2n+1, n): centre, then ``mean ± c S[:, i]``."""
    n = mean.shape[0]
    for j in range(n):
        X[0, j] = mean[j]
    for i in range(n):
        for j in range(n):
            off = c * S[j, i]
            X[1 + i, j] = mean[j] + off
            X[1 + n + i, j] = mean[j] - off


@nb.njit(cache=True)
def _weighted_mean(Y: NDArray, W: NDArray, a0: int, a1: int, out: NDArray) -> None:
    """:func:`estimators.sigma_points.weighted_mean` with angular entries a0, a1 (−1: none)."""
    k, n = Y.shape
    for j in range(n):
        acc = 0.0
        for i in range(k):
            acc += W[i] * Y[i, j]
        out[j] = acc
    for a in (a0, a1):
        if a < 0:
            continue
        ref = Y[0, a]
        acc = 0.0
        for i in range(k):
            acc += _wrap_residual(Y[i, a] - ref) * W[i]
        out[a] = wrap_scalar(ref + acc)


@nb.njit(cache=True)
def _tria(A: NDArray, S: NDArray) -> None:
    """Lower ``S`` (n, n), non-negative diagonal, with ``S Sᵀ = A Aᵀ``; A (n, k) is overwritten.

    Householder QR of ``Aᵀ`` done in place on the rows of A (row j of A is column j of
    Aᵀ); ``S = Rᵀ`` with each column's sign flipped to make the diagonal positive.
    """
    n, k = A.shape
    for j in range(n):
        norm2 = 0.0
        for t in range(j, k):
            norm2 += A[j, t] * A[j, t]
        norm = math.sqrt(norm2)
        if norm == 0.0:
            continue
        x0 = A[j, j]
        alpha = -norm if x0 >= 0.0 else norm
        v0 = x0 - alpha
        vnorm2 = norm2 - x0 * x0 + v0 * v0
        A[j, j] = v0  # v = (x0 − α, x_{j+1:}), kept in row j until the others are reflected
        for r in range(j + 1, n):
            dot = 0.0
            for t in range(j, k):
                dot += A[j, t] * A[r, t]
            s = 2.0 * dot / vnorm2
            for t in range(j, k):
                A[r, t] -= s * A[j, t]
        A[j, j] = alpha
    for i in range(n):
        for j in range(n):
            S[i, j] = 0.0
    for j in range(n):
        sign = -1.0 if A[j, j] < 0.0 else 1.0
        for i in range(j, n):
            S[i, j] = sign * A[i, j]  # S = Rᵀ, R[j, i] = (Aᵀ reflected)[j, i]


@nb.njit(cache=True)
def _cholupdate(S: NDArray, x: NDArray, weight: float) -> bool:
    """In place ``S S ᵀ + weight x xᵀ`` (x is overwritten); False if it is not PD."""
    n = S.shape[0]
    sign = 1.0 if weight > 0.0 else (-1.0 if weight < 0.0 else 0.0)
    root = math.sqrt(abs(weight))
    for i in range(n):
        x[i] *= root
    for k in range(n):
        Skk = S[k, k]
        r = math.sqrt(max(Skk * Skk + sign * x[k] * x[k], 0.0))
        if not (Skk > 0.0 and r > 0.0):
            return False
        c = r / Skk
        s = x[k] / Skk
        S[k, k] = r
        for i in range(k + 1, n):
            col = (S[i, k] + sign * s * x[i]) / c
            x[i] = c * x[i] - s * col
            S[i, k] = col
    return True


@nb.njit(cache=True)
def _sqrt_moments(
    D: NDArray, Wc: NDArray, noise: NDArray, S: NDArray, A: NDArray, tmp: NDArray
) -> bool:
    """S with ``S Sᵀ = Σ W^c_i D_i D_iᵀ + L Lᵀ``: the QR of the compound matrix (A is
    scratch, (n, k − first + q)), the centre downdated when ``W^c_0 < 0``."""
    k, n = D.shape
    first = 0 if Wc[0] >= 0.0 else 1
    q = noise.shape[1]
    for i in range(first, k):
        w = math.sqrt(abs(Wc[i]))
        for j in range(n):
            A[j, i - first] = D[i, j] * w
    for t in range(q):
        for j in range(n):
            A[j, k - first + t] = noise[j, t]
    _tria(A, S)
    if first == 1:
        for j in range(n):
            tmp[j] = D[0, j]
        return _cholupdate(S, tmp, Wc[0])
    return True


@nb.njit(cache=True)
def _outer(S: NDArray, out: NDArray) -> None:
    """``out = S Sᵀ``."""
    n = S.shape[0]
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for t in range(n):
                acc += S[i, t] * S[j, t]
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
        mean: Posterior means [v, ω, x, y, θ], shape (B, 5).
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
    first = 0 if Wc[0] >= 0.0 else 1
    x_out = np.empty((B, _N))
    S_out = np.empty((B, _N, _N))
    P_out = np.empty((B, _N, _N))
    X = np.empty((k, _N))
    D = np.empty((k, _N))
    L = np.zeros((_N, 2))
    A = np.empty((_N, k - first + 2))
    tmp = np.empty(_N)
    ok = True
    for b in range(B):
        _points(mean[b], chol[b], c, X)
        for i in range(k):  # Eq. (4.1) with p = 0, in place
            v, w, th = X[i, 0], X[i, 1], X[i, 4]
            ct, st = math.cos(th), math.sin(th)
            X[i, 2] = X[i, 2] + v * ct * dt - 0.5 * v * w * st * dt**2
            X[i, 3] = X[i, 3] + v * st * dt + 0.5 * v * w * ct * dt**2
            X[i, 4] = wrap_scalar(th + w * dt)
        xb = x_out[b]
        _weighted_mean(X, Wm, 4, -1, xb)
        for i in range(k):
            for j in range(_N):
                D[i, j] = X[i, j] - xb[j]
            D[i, 4] = _wrap_residual(D[i, 4])
        th0 = mean[b, 4]  # L_Q = W(x̄) diag(σ_a, σ_α), at the prior mean
        L[0, 0] = dt * accel_std
        L[1, 1] = dt * alpha_std
        L[2, 0] = 0.5 * math.cos(th0) * dt**2 * accel_std
        L[3, 0] = 0.5 * math.sin(th0) * dt**2 * accel_std
        L[4, 1] = 0.5 * dt**2 * alpha_std
        ok &= _sqrt_moments(D, Wc, L, S_out[b], A, tmp)
        _outer(S_out[b], P_out[b])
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
    first = 0 if Wc[0] >= 0.0 else 1
    x_out = np.empty((B, _N))
    S_out = np.empty((B, _N, _N))
    P_out = np.empty((B, _N, _N))
    nu_out = np.empty((B, _M))
    Pzz_out = np.empty((B, _M, _M))
    X = np.empty((k, _N))
    Z = np.empty((k, _M))
    Dx = np.empty((k, _N))
    Dz = np.empty((k, _M))
    zhat = np.empty(_M)
    Sz = np.empty((_M, _M))
    Az = np.empty((_M, k - first + _M))
    Ax = np.empty((_N, k - first + _M))
    Pxz = np.empty((_N, _M))
    K = np.empty((_N, _M))
    tmp = np.empty(_N)
    ok = True
    for b in range(B):
        mb = mean[b]
        _points(mb, chol[b], c, X)
        xf, yf, thf = pose[b, 0], pose[b, 1], pose[b, 2]
        for i in range(k):  # Eq. (4.2)
            dx, dy = X[i, 2] - xf, X[i, 3] - yf
            Z[i, 0] = math.hypot(dx, dy)
            Z[i, 1] = wrap_scalar(math.atan2(dy, dx) - thf)
            Z[i, 2] = wrap_scalar(X[i, 4] - thf)
        _weighted_mean(Z, Wm, 1, 2, zhat)
        for i in range(k):
            for j in range(_M):
                Dz[i, j] = Z[i, j] - zhat[j]
            Dz[i, 1] = _wrap_residual(Dz[i, 1])
            Dz[i, 2] = _wrap_residual(Dz[i, 2])
            for j in range(_N):
                Dx[i, j] = X[i, j] - mb[j]
            Dx[i, 4] = _wrap_residual(Dx[i, 4])
        ok &= _sqrt_moments(Dz, Wc, R_sqrt, Sz, Az, tmp)
        for j in range(_N):  # P_xz = Σ W^c_i ΔX_i ΔZ_iᵀ
            for t in range(_M):
                acc = 0.0
                for i in range(k):
                    acc += Dx[i, j] * Wc[i] * Dz[i, t]
                Pxz[j, t] = acc
        Pzz = Pzz_out[b]
        _outer(Sz, Pzz)
        _gain(Pxz, Pzz, K)
        nu = nu_out[b]
        for t in range(_M):
            nu[t] = z[b, t] - zhat[t]
        nu[1] = _wrap_residual(nu[1])
        nu[2] = _wrap_residual(nu[2])
        xb = x_out[b]
        for j in range(_N):
            acc = 0.0
            for t in range(_M):
                acc += K[j, t] * nu[t]
            xb[j] = mb[j] + acc
        xb[4] = wrap_scalar(xb[4])
        Sb = S_out[b]
        if qr_posterior:  # tria([√W^c (ΔX_i − K ΔZ_i), K L_R]), reusing Dx for the E_i
            for i in range(k):
                for j in range(_N):
                    acc = 0.0
                    for t in range(_M):
                        acc += K[j, t] * Dz[i, t]
                    Dx[i, j] -= acc
            KL = np.empty((_N, _M))
            for j in range(_N):
                for t in range(_M):
                    acc = 0.0
                    for s in range(_M):
                        acc += K[j, s] * R_sqrt[s, t]
                    KL[j, t] = acc
            ok &= _sqrt_moments(Dx, Wc, KL, Sb, Ax, tmp)
        else:  # S⁻ downdated by each column of U = K S_z
            Sb[:, :] = chol[b]
            for t in range(_M):
                for j in range(_N):
                    acc = 0.0
                    for s in range(_M):
                        acc += K[j, s] * Sz[s, t]
                    tmp[j] = acc
                ok &= _cholupdate(Sb, tmp, -1.0)
        if mask[b]:
            _outer(Sb, P_out[b])
        else:  # not measured: the prior stays (its posterior was computed all the same)
            xb[:] = mb
            Sb[:, :] = chol[b]
            P_out[b] = cov[b]
    return x_out, S_out, P_out, nu_out, Pzz_out, ok


@nb.njit(cache=True)
def cholesky_ok(P: NDArray) -> NDArray:
    """Whether each matrix of ``P`` (B, n, n) has a Cholesky factor, with margin.

    Pivot j must exceed ``n·ε·P_jj``: what is left of the diagonal entry after
    elimination is above its own rounding (NaN fails). Scale-free: a well-determined
    variance of 1e-18 beside one of 1 passes; a near-singular correlation does not.
    True here means ``np.linalg.cholesky`` succeeds too. Only the lower triangle is
    read.

    Returns:
        Bool, shape (B,).
    """
    B, n = P.shape[0], P.shape[1]
    out = np.ones(B, dtype=np.bool_)
    L = np.empty((n, n))
    eps = n * 2.220446049250313e-16
    for b in range(B):
        for j in range(n):
            acc = P[b, j, j]
            for k in range(j):
                acc -= L[j, k] * L[j, k]
            if not acc > eps * P[b, j, j]:  # also catches NaN and P_jj <= 0
                out[b] = False
                break
            d = math.sqrt(acc)
            L[j, j] = d
            for i in range(j + 1, n):
                acc = P[b, i, j]
                for k in range(j):
                    acc -= L[i, k] * L[j, k]
                L[i, j] = acc / d
    return out


@nb.njit(cache=True)
def innovations_ok(nu: NDArray, S: NDArray, limit: float) -> bool:
    """Whether every innovation ``nu`` (B, m) is below ``limit`` standard deviations of
    its covariance ``S`` (B, m, m), every variance > 0 (NaN fails)."""
    for b in range(nu.shape[0]):
        for i in range(nu.shape[1]):
            var = S[b, i, i]
            if not (var > 0.0 and abs(nu[b, i]) < limit * math.sqrt(var)):
                return False
    return True
