"""Batched linear algebra the square-root filters need and NumPy/filterpy lack.

Written here: a batched Cholesky rank-1 update/downdate (``cholupdate``; filterpy has
none, SciPy only unbatched ``qr_update``) and the "tria" operation (the lower
triangular factor of ``A Aᵀ`` from a batched QR of ``Aᵀ``). Everything runs over
arbitrary leading batch axes; the only Python loops are over the matrix dimension.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from estimators.kernels import cholesky_ok

__all__ = [
    "EIGEN_FLOOR",
    "cholupdate",
    "floor_eigenvalues",
    "not_positive_definite",
    "symmetrize",
    "tria",
]

#: Smallest eigenvalue, relative to the largest, that :func:`floor_eigenvalues` lifts
#: a covariance without a Cholesky factor to (a condition number of 1e12, far from
#: where the factorization fails).
EIGEN_FLOOR = 1e-12


def symmetrize(P: NDArray) -> NDArray:
    """``½ (P + Pᵀ)`` over the last two axes, shape (..., n, n)."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def not_positive_definite(P: NDArray) -> NDArray[np.bool_] | None:
    """Which matrices of ``P`` (..., n, n) need repair: None if every one has a
    Cholesky factor.

    One compiled Cholesky attempt per matrix (:func:`estimators.kernels.cholesky_ok`:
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


def tria(A: NDArray) -> NDArray:
    """Lower triangular ``S`` with ``S Sᵀ = A Aᵀ``, from a QR of ``Aᵀ``.

    Args:
        A: Compound matrices, shape (..., n, k) with k ≥ n.

    Returns:
        ``S``, shape (..., n, n), lower triangular with a non-negative diagonal.
    """
    r = np.linalg.qr(np.swapaxes(A, -1, -2), mode="r")  # (..., n, n) upper: Aᵀ = Q r
    S = np.swapaxes(r, -1, -2)
    sign = np.where(np.diagonal(S, axis1=-2, axis2=-1) < 0.0, -1.0, 1.0)
    return S * sign[..., None, :]


def cholupdate(S: NDArray, x: NDArray, weight: float | NDArray) -> NDArray:
    """Rank-1 update of a lower Cholesky factor: ``S' S'ᵀ = S Sᵀ + weight · x xᵀ``.

    A negative ``weight`` is a downdate. Classic column-by-column Givens form
    (Golub & Van Loan §6.5.4), vectorized over the batch.

    Args:
        S: Lower Cholesky factors, shape (..., n, n), positive diagonal.
        x: Update vectors, shape (..., n).
        weight: Scalar or shape broadcastable to (...).

    Returns:
        The updated factor, shape (..., n, n), lower triangular, positive diagonal.

    Raises:
        numpy.linalg.LinAlgError: If a downdate would leave the matrix indefinite.
    """
    S = np.array(S, dtype=float, copy=True)
    w = np.asarray(weight, dtype=float)
    sign = np.sign(w)
    x = np.array(x, dtype=float, copy=True) * np.sqrt(np.abs(w))[..., None]
    x = np.broadcast_to(x, S.shape[:-1]).copy()
    sign = np.broadcast_to(sign, S.shape[:-2])
    n = S.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore"):  # failures: checked below
        for k in range(n):
            Skk = S[..., k, k]
            # a failed downdate gives r = 0 here; the final diagonal check reports it
            r = np.sqrt(np.maximum(Skk**2 + sign * x[..., k] ** 2, 0.0))
            c = r / Skk
            s = x[..., k] / Skk
            S[..., k, k] = r
            if k + 1 < n:
                col = (S[..., k + 1 :, k] + (sign * s)[..., None] * x[..., k + 1 :]) / c[..., None]
                x[..., k + 1 :] = c[..., None] * x[..., k + 1 :] - s[..., None] * col
                S[..., k + 1 :, k] = col
    if not np.all(np.diagonal(S, axis1=-2, axis2=-1) > 0.0):
        raise np.linalg.LinAlgError(
            "cholupdate: the downdate would make the matrix not positive definite"
        )
    return S
