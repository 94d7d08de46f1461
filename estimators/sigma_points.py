"""Batched sigma-point sets, weights, angle-aware moments and the unscented transform.

Written here because filterpy's ``MerweScaledSigmaPoints`` and
``spherical_radial_sigmas`` generate points for one filter at a time. Point order
matches filterpy: ``X_0 = x̄``, ``X_i = x̄ + c S_{:,i}``, ``X_{n+i} = x̄ − c S_{:,i}``
(cubature sets omit ``X_0``), where ``S`` is the lower Cholesky factor of P.

:func:`unscented_transform` (filterpy's, batched, also in square-root form) is the one
place the moments of propagated points are taken: the UKF, CKF, SRUKF and SPPF call it,
and the compiled SRUKF steps (:mod:`estimators.kernels`) call its scalar-loop core
:func:`unscented_transform_into` — the same ``numba`` function the numpy callers reach
through a generalized ufunc, as in :mod:`formation_env.kinematics`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numba as nb
import numpy as np
from numpy.typing import NDArray

from estimators.linalg import cholupdate_into, tria_into
from formation_env.kinematics import wrap_scalar

_TWO_PI = 2.0 * np.pi

__all__ = [
    "SigmaSet",
    "cdkf_set",
    "cubature_set",
    "merwe_set",
    "outer_sum",
    "points",
    "points_into",
    "sqrt_moments",
    "sqrt_moments_into",
    "unscented_transform",
    "unscented_transform_into",
    "weighted_mean",
    "weighted_mean_into",
    "wrap_residual",
]


@dataclasses.dataclass(frozen=True)
class SigmaSet:
    """Spread and weights of a sigma-point set for dimension n.

    Attributes:
        n: State dimension.
        c: Spread: points sit at ``x̄ ± c S_{:,i}``.
        Wm: Mean weights, shape (k,), k = 2n+1 (or 2n without centre).
        Wc: Covariance weights, shape (k,).
        center: Whether ``X_0 = x̄`` is part of the set.
    """

    n: int
    c: float
    Wm: NDArray[np.float64]
    Wc: NDArray[np.float64]
    center: bool = True


def merwe_set(n: int, alpha: float, beta: float, kappa: float) -> SigmaSet:
    """Scaled unscented set (thesis App. A, "UKF"; filterpy ``MerweScaledSigmaPoints``).

    ``λ = α²(n + κ) − n``, ``c = √(n + λ)``, ``W_0^m = λ/(n+λ)``,
    ``W_0^c = W_0^m + 1 − α² + β``, ``W_i = 1/(2(n+λ))``.

    Raises:
        ValueError: If ``n + λ ≤ 0``.
    """
    lam = alpha**2 * (n + kappa) - n
    if not n + lam > 0:
        raise ValueError(
            f"UKF needs alpha**2 * (n + kappa) > 0, got alpha={alpha!r}, kappa={kappa!r}"
        )
    Wm = np.full(2 * n + 1, 0.5 / (n + lam))
    Wc = Wm.copy()
    Wm[0] = lam / (n + lam)
    Wc[0] = lam / (n + lam) + 1.0 - alpha**2 + beta
    return SigmaSet(n=n, c=float(np.sqrt(n + lam)), Wm=Wm, Wc=Wc)


def cubature_set(n: int) -> SigmaSet:
    """Third-degree spherical-radial cubature set: ``x̄ ± √n S_{:,i}``, weights 1/(2n)."""
    W = np.full(2 * n, 0.5 / n)
    return SigmaSet(n=n, c=float(np.sqrt(n)), Wm=W, Wc=W.copy(), center=False)


def cdkf_set(n: int, h: float) -> SigmaSet:
    """Central-difference set (thesis App. A, "CDKF"): ``w_0 = (h² − n)/h²``, ``w_i = 1/(2h²)``.

    ``Wc`` is unused by the CDKF (its covariance is built from divided differences)
    and set equal to ``Wm``.
    """
    if not h > 1.0:
        raise ValueError(f"CDKF h must be > 1, got {h!r}")
    W = np.full(2 * n + 1, 0.5 / h**2)
    W[0] = (h**2 - n) / h**2
    return SigmaSet(n=n, c=float(h), Wm=W, Wc=W.copy())


@nb.njit(cache=True)
def points_into(mean: NDArray, S: NDArray, c: float, X: NDArray) -> None:
    """Sigma points of ``N(mean (n,), S Sᵀ)`` into X (k, n): the centre if k = 2n + 1,
    then ``mean + c S[:, i]``, then ``mean − c S[:, i]``."""
    n = mean.shape[0]
    first = X.shape[0] - 2 * n
    for j in range(n):
        if first:
            X[0, j] = mean[j]
    for i in range(n):
        for j in range(n):
            off = c * S[j, i]
            X[first + i, j] = mean[j] + off
            X[first + n + i, j] = mean[j] - off


@nb.guvectorize(
    ["void(float64[:], float64[:, :], float64, float64[:], float64[:, :])"],
    "(n),(n,n),(),(k)->(k,n)",
    cache=True,
)
def _points_gu(mean, S, c, like, X):  # like: the weights, for the number of points
    points_into(mean, S, c, X)


def points(mean: NDArray, S: NDArray, sset: SigmaSet) -> NDArray:
    """Sigma points of ``N(mean, S Sᵀ)`` (:func:`points_into` over the batch).

    Args:
        mean: Means, shape (..., n).
        S: Lower Cholesky factors, shape (..., n, n).
        sset: The point set.

    Returns:
        Points, shape (..., k, n): centre (if any), then ``+c S`` columns, then ``−c S``.
    """
    return np.asarray(
        _points_gu(np.asarray(mean, dtype=float), np.asarray(S, dtype=float), sset.c, sset.Wm)
    )


@nb.njit(cache=True, inline="always")
def wrap_residual(d: float) -> float:
    """``d − 2π round(d / 2π)``: an angle residual in [-π, π] (the filters' residual wrap)."""
    return d - _TWO_PI * np.round(d / _TWO_PI)


@nb.njit(cache=True)
def weighted_mean_into(Y: NDArray, W: NDArray, is_angle: NDArray, out: NDArray) -> None:
    """:func:`weighted_mean` of points Y (k, n) into out (n,); ``is_angle`` (n,) bool."""
    k, n = Y.shape
    for j in range(n):
        acc = 0.0
        for i in range(k):
            acc += W[i] * Y[i, j]
        out[j] = acc
    for a in range(n):
        if not is_angle[a]:
            continue
        ref = Y[0, a]
        acc = 0.0
        for i in range(k):
            acc += wrap_residual(Y[i, a] - ref) * W[i]
        out[a] = wrap_scalar(ref + acc)


@nb.njit(cache=True)
def residuals_into(Y: NDArray, mean: NDArray, is_angle: NDArray, D: NDArray) -> None:
    """``D_i = Y_i − mean`` (k, n), the angular entries wrapped to [-π, π]."""
    k, n = Y.shape
    for i in range(k):
        for j in range(n):
            d = Y[i, j] - mean[j]
            D[i, j] = wrap_residual(d) if is_angle[j] else d


@nb.njit(cache=True)
def sqrt_moments_into(D: NDArray, Wc: NDArray, noise: NDArray, S: NDArray) -> bool:
    """S (n, n) with ``S Sᵀ = Σ W^c_i D_i D_iᵀ + L Lᵀ`` for residuals D (k, n), L (n, q).

    The QR of the compound matrix ``[√W^c_i D_i, L]`` (:func:`~estimators.linalg.tria_into`),
    the centre point inside it when ``W^c_0 ≥ 0``, else a Cholesky downdate by it
    (van der Merwe & Wan 2001). False if that downdate fails.
    """
    k, n = D.shape
    first = 0 if Wc[0] >= 0.0 else 1
    q = noise.shape[1]
    A = np.empty((n, k - first + q))
    for i in range(first, k):
        w = math.sqrt(abs(Wc[i]))
        for j in range(n):
            A[j, i - first] = D[i, j] * w
    for t in range(q):
        for j in range(n):
            A[j, k - first + t] = noise[j, t]
    tria_into(A, S)
    if first == 1:
        tmp = D[0].copy()
        return cholupdate_into(S, tmp, Wc[0])
    return True


@nb.njit(cache=True)
def cov_moments_into(D: NDArray, Wc: NDArray, noise: NDArray, P: NDArray) -> None:
    """P (n, n) = ``Σ W^c_i D_i D_iᵀ + N`` for residuals D (k, n), noise covariance N."""
    k, n = D.shape
    for a in range(n):
        for b in range(n):
            acc = 0.0
            for i in range(k):
                acc += D[i, a] * Wc[i] * D[i, b]
            P[a, b] = acc + noise[a, b]


@nb.njit(cache=True)
def unscented_transform_into(
    Y: NDArray,
    Wm: NDArray,
    Wc: NDArray,
    noise: NDArray,
    is_angle: NDArray,
    square_root: bool,
    mean: NDArray,
    D: NDArray,
    C: NDArray,
) -> bool:
    """The unscented transform of points Y (k, n): mean (n,), residuals D (k, n) and
    covariance C = P (``noise`` a covariance (n, n)) or its lower factor C = S
    (``square_root``; ``noise`` a factor (n, q)). False if a downdate failed."""
    weighted_mean_into(Y, Wm, is_angle, mean)
    residuals_into(Y, mean, is_angle, D)
    if square_root:
        return sqrt_moments_into(D, Wc, noise, C)
    cov_moments_into(D, Wc, noise, C)
    return True


_UT_SIG = "(k,n),(k),(k),(n,q),(n)->(n),(k,n),(n,n),()"
_UT_TYPES = [
    "void(float64[:, :], float64[:], float64[:], float64[:, :], boolean[:], "
    "float64[:], float64[:, :], float64[:, :], boolean[:])"
]


@nb.guvectorize(_UT_TYPES, _UT_SIG, cache=True)
def _ut_cov_gu(Y, Wm, Wc, noise, is_angle, mean, D, C, ok):
    ok[0] = unscented_transform_into(Y, Wm, Wc, noise, is_angle, False, mean, D, C)


@nb.guvectorize(_UT_TYPES, _UT_SIG, cache=True)
def _ut_sqrt_gu(Y, Wm, Wc, noise, is_angle, mean, D, C, ok):
    ok[0] = unscented_transform_into(Y, Wm, Wc, noise, is_angle, True, mean, D, C)


@nb.guvectorize(
    ["void(float64[:, :], float64[:], float64[:, :], float64[:, :], boolean[:])"],
    "(k,n),(k),(n,q)->(n,n),()",
    cache=True,
)
def _sqrt_moments_gu(D, Wc, noise, S, ok):
    ok[0] = sqrt_moments_into(D, Wc, noise, S)


@nb.guvectorize(
    ["void(float64[:, :], float64[:], float64[:, :], float64[:, :])"],
    "(k,n),(k),(n,n)->(n,n)",
    cache=True,
)
def _cov_moments_gu(D, Wc, noise, P):
    cov_moments_into(D, Wc, noise, P)


_DOWNDATE_FAILED = "cholupdate: the downdate would make the matrix not positive definite"


def sqrt_moments(D: NDArray, Wc: NDArray, noise_sqrt: NDArray) -> NDArray:
    """Lower S with ``S Sᵀ = Σ W^c_i D_i D_iᵀ + L Lᵀ`` (:func:`sqrt_moments_into`).

    Args:
        D: Residuals, shape (..., k, n).
        Wc: Weights, shape (k,).
        noise_sqrt: Factor L, shape (..., n, q), broadcast over the batch.

    Returns:
        S, shape (..., n, n).

    Raises:
        numpy.linalg.LinAlgError: If the centre downdate (``W^c_0 < 0``) fails.
    """
    S, ok = _sqrt_moments_gu(
        np.asarray(D, dtype=float), np.asarray(Wc, dtype=float), np.asarray(noise_sqrt, dtype=float)
    )
    if not np.all(ok):
        raise np.linalg.LinAlgError(_DOWNDATE_FAILED)
    return np.asarray(S)


def unscented_transform(
    Y: NDArray,
    Wm: NDArray,
    Wc: NDArray,
    noise: NDArray,
    *,
    angles: tuple[int, ...] = (),
    mean_fn: Callable[[NDArray, NDArray], NDArray] | None = None,
    residual_fn: Callable[[NDArray, NDArray], NDArray] | None = None,
    square_root: bool = False,
) -> tuple[NDArray, NDArray, NDArray]:
    """Mean and covariance of propagated sigma points (filterpy's ``unscented_transform``).

    ``ȳ = Σ W^m_i Y_i`` (circular in ``angles``), ``ΔY_i = Y_i − ȳ`` (angles wrapped),
    ``P = Σ W^c_i ΔY_i ΔY_iᵀ + N``; with ``square_root`` its lower factor
    ``S = tria([√W^c_i ΔY_i, L])`` (the centre downdated when ``W^c_0 < 0``) for a
    noise factor ``L``. ``mean_fn``/``residual_fn`` replace the angle-aware mean and
    residual (filterpy's hooks); without them the whole transform is one compiled call
    (:func:`unscented_transform_into`).

    Args:
        Y: Propagated points, shape (..., k, n).
        Wm, Wc: Mean and covariance weights, shape (k,).
        noise: Additive noise covariance N (..., n, n), or with ``square_root`` a
            factor L (..., n, q), broadcast over the batch.
        angles: Angular indices.
        mean_fn: ``(Y (..., k, n), Wm (k,)) -> (..., n)``.
        residual_fn: ``(a, b) -> a − b``, batched.
        square_root: Return the lower factor S instead of P.

    Returns:
        ``(ȳ (..., n), P or S (..., n, n), ΔY (..., k, n))``.

    Raises:
        numpy.linalg.LinAlgError: If the centre downdate (``W^c_0 < 0``) fails.
    """
    Y = np.asarray(Y, dtype=float)
    noise = np.asarray(noise, dtype=float)
    n = Y.shape[-1]
    if mean_fn is None and residual_fn is None:
        is_angle = np.zeros(n, dtype=bool)
        is_angle[list(angles)] = True
        gu = _ut_sqrt_gu if square_root else _ut_cov_gu
        mean, D, C, ok = gu(Y, Wm, Wc, noise, is_angle)
    else:
        mean = mean_fn(Y, Wm) if mean_fn is not None else weighted_mean(Y, Wm, angles)
        if residual_fn is not None:
            D = residual_fn(Y, mean[..., None, :])
        else:
            D = Y - mean[..., None, :]
            for i in angles:
                D[..., i] -= _TWO_PI * np.round(D[..., i] / _TWO_PI)
        D = np.ascontiguousarray(D, dtype=float)
        C = sqrt_moments(D, Wc, noise) if square_root else _cov_moments_gu(D, Wc, noise)
        ok = True
    if not np.all(ok):
        raise np.linalg.LinAlgError(_DOWNDATE_FAILED)
    return np.asarray(mean), np.asarray(C), np.asarray(D)


def weighted_mean(Y: NDArray, W: NDArray, angles: tuple[int, ...] = ()) -> NDArray:
    """Weighted mean of points with circular means for the angular entries.

    Angles are averaged as residuals about the first point,
    ``ā = a_0 + Σ W_i wrap(a_i − a_0)``, then wrapped: exact for any spread below π
    and, unlike ``atan2(Σ W sin, Σ W cos)``, unbiased for the negative centre
    weights of small-α sets. Non-angular entries are the plain weighted sum
    (:func:`weighted_mean_into` over the batch).

    Args:
        Y: Points, shape (..., k, n).
        W: Weights, shape (k,), summing to 1.
        angles: Angular indices.

    Returns:
        Means, shape (..., n).
    """
    Y = np.asarray(Y, dtype=float)
    is_angle = np.zeros(Y.shape[-1], dtype=bool)
    is_angle[list(angles)] = True
    return np.asarray(_weighted_mean_gu(Y, np.asarray(W, dtype=float), is_angle))


@nb.guvectorize(
    ["void(float64[:, :], float64[:], boolean[:], float64[:])"], "(k,n),(k),(n)->(n)", cache=True
)
def _weighted_mean_gu(Y, W, is_angle, out):
    weighted_mean_into(Y, W, is_angle, out)


def outer_sum(W: NDArray, A: NDArray, B: NDArray) -> NDArray:
    """``Σ_k W_k A_k B_kᵀ`` for points A (..., k, n), B (..., k, m) -> (..., n, m)."""
    return np.swapaxes(A * W[:, None], -1, -2) @ B
