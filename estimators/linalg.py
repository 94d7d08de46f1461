"""Batched linear algebra the square-root filters need and NumPy/filterpy lack.

Written here: a Cholesky rank-1 update/downdate (``cholupdate``; filterpy has none,
SciPy only unbatched ``qr_update``), the "tria" operation (the lower triangular factor
of ``A Aᵀ`` from a QR of ``Aᵀ``) and a definiteness test. Like
:mod:`formation_env.kinematics`, each is a scalar-loop ``numba`` function on one
matrix (:func:`tria_into`, :func:`cholupdate_into`, :func:`cholesky_ok`), which the
compiled filter steps (:mod:`estimators.kernels`) call directly, exposed to numpy
callers as a generalized ufunc over arbitrary leading batch axes (:func:`tria`,
:func:`cholupdate`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "EIGEN_FLOOR",
    "cholesky_ok",
    "cholupdate",
    "cholupdate_into",
    "floor_eigenvalues",
    "not_positive_definite",
    "symmetrize",
    "tria",
    "tria_into",
]

#: Smallest eigenvalue, relative to the largest, that :func:`floor_eigenvalues` lifts
#: a covariance without a Cholesky factor to (a condition number of 1e12, far from
#: where the factorization fails).
EIGEN_FLOOR = 1e-12


@nb.njit(cache=True)
def tria_into(A: NDArray, S: NDArray) -> None:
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
def cholupdate_into(S: NDArray, x: NDArray, weight: float) -> bool:
    """In place ``S ← S'`` with ``S' S'ᵀ = S Sᵀ + weight x xᵀ`` (x is overwritten).

    Classic column-by-column Givens form (Golub & Van Loan §6.5.4). Returns False
    (leaving S partly updated) if a downdate would make the matrix indefinite.
    """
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


def symmetrize(P: NDArray) -> NDArray:
    """``½ (P + Pᵀ)`` over the last two axes, shape (..., n, n)."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def not_positive_definite(P: NDArray) -> NDArray[np.bool_] | None:
    """Which matrices of ``P`` (..., n, n) need repair: None if every one has a
    Cholesky factor.

    One compiled Cholesky attempt per matrix (:func:`cholesky_ok`:
    each pivot above the rounding of its diagonal entry). A ``P`` with NaN or inf gives
    an all-False mask: there is nothing to repair, and the caller reports it.
    """
    n = P.shape[-1]
    ok = cholesky_ok(np.ascontiguousarray(P, dtype=float).reshape(-1, n, n))
    if ok.all():
        return None
    if not np.isfinite(P).all():
        return np.zeros(P.shape[:-2], dtype=bool)
    return ~ok.reshape(P.shape[:-2])


def floor_eigenvalues(P: NDArray, bad: NDArray[np.bool_] | None = None) -> NDArray:
    """``P`` (..., n, n) made positive definite where it is not, unchanged elsewhere.

    The elements :func:`not_positive_definite` flags (or ``bad``) get
    ``V max(λ, f) Vᵀ`` with ``f = EIGEN_FLOOR · λ_max`` (the smallest normal float if
    λ_max ≤ 0): the nearest matrix in the 2-norm with that floor, symmetric by
    construction. If no element is flagged, ``P`` itself is returned.

    Args:
        P: Symmetric matrices, shape (..., n, n).
        bad: Elements to repair, shape (...); computed when None.

    Returns:
        ``P`` (the same object) or a repaired copy, shape (..., n, n).
    """
    if bad is None:
        bad = not_positive_definite(P)
    if bad is None or not bad.any():
        return P
    lam, V = np.linalg.eigh(np.where(bad[..., None, None], P, np.eye(P.shape[-1])))
    top = lam[..., -1:]
    floor = np.where(top > 0.0, EIGEN_FLOOR * top, np.finfo(float).tiny)
    fixed = symmetrize((V * np.maximum(lam, floor)[..., None, :]) @ np.swapaxes(V, -1, -2))
    return np.where(bad[..., None, None], fixed, P)


@nb.guvectorize(["void(float64[:, :], float64[:, :])"], "(n,k)->(n,n)", cache=True)
def _tria_gu(A, S):
    tria_into(A.copy(), S)


@nb.guvectorize(
    ["void(float64[:, :], float64[:], float64, float64[:, :], boolean[:])"],
    "(n,n),(n),()->(n,n),()",
    cache=True,
)
def _cholupdate_gu(S, x, weight, out, ok):
    out[:, :] = S
    ok[0] = cholupdate_into(out, x.copy(), weight)


def tria(A: NDArray) -> NDArray:
    """Lower triangular ``S`` with ``S Sᵀ = A Aᵀ``, from a QR of ``Aᵀ`` (:func:`tria_into`).

    Args:
        A: Compound matrices, shape (..., n, k) with k ≥ n.

    Returns:
        ``S``, shape (..., n, n), lower triangular with a non-negative diagonal.
    """
    return np.asarray(_tria_gu(np.asarray(A, dtype=float)))


def cholupdate(S: NDArray, x: NDArray, weight: float | NDArray) -> NDArray:
    """Rank-1 update of a lower Cholesky factor: ``S' S'ᵀ = S Sᵀ + weight · x xᵀ``.

    A negative ``weight`` is a downdate (:func:`cholupdate_into` on each matrix).

    Args:
        S: Lower Cholesky factors, shape (..., n, n), positive diagonal.
        x: Update vectors, shape (..., n).
        weight: Scalar or shape broadcastable to (...).

    Returns:
        The updated factor, shape (..., n, n), lower triangular, positive diagonal.

    Raises:
        numpy.linalg.LinAlgError: If a downdate would leave the matrix indefinite.
    """
    out, ok = _cholupdate_gu(
        np.asarray(S, dtype=float), np.asarray(x, dtype=float), np.asarray(weight, dtype=float)
    )
    if not np.all(ok):
        raise np.linalg.LinAlgError(
            "cholupdate: the downdate would make the matrix not positive definite"
        )
    return np.asarray(out)
