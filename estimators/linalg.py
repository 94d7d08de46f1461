"""Batched linear algebra the square-root filters need and NumPy/filterpy lack.

Written here: a batched Cholesky rank-1 update/downdate (``cholupdate``; filterpy has
none, SciPy only unbatched ``qr_update``) and the "tria" operation (the lower
triangular factor of ``A Aᵀ`` from a batched QR of ``Aᵀ``). Everything runs over
arbitrary leading batch axes; the only Python loops are over the matrix dimension.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["cholupdate", "symmetrize", "tria"]


def symmetrize(P: NDArray) -> NDArray:
    """``½ (P + Pᵀ)`` over the last two axes, shape (..., n, n)."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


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

    A negative ``weight`` is a downdate. Product form (Gill, Golub, Murray & Saunders
    1974): with ``p = S⁻¹ x`` and ``β_j = 1 + weight Σ_{i≤j} p_i²``,
    ``S Sᵀ + w x xᵀ = S (I + w p pᵀ) Sᵀ`` and ``I + w p pᵀ = L Lᵀ`` in closed form,
    ``L_jj = √(β_j / β_{j−1})``, ``L_ij = w p_i p_j / √(β_j β_{j−1})`` (i > j), so
    ``S' = S L``: a triangular solve, a cumulative sum and a product, vectorized over
    the batch with no loop over the dimension.

    Args:
        S: Lower Cholesky factors, shape (..., n, n), positive diagonal.
        x: Update vectors, shape (..., n).
        weight: Scalar or shape broadcastable to (...).

    Returns:
        The updated factor, shape (..., n, n), lower triangular, positive diagonal.

    Raises:
        numpy.linalg.LinAlgError: If a downdate would leave the matrix indefinite.
    """
    S = np.asarray(S, dtype=float)
    w = np.asarray(weight, dtype=float)[..., None]
    n = S.shape[-1]
    x = np.broadcast_to(np.asarray(x, dtype=float), S.shape[:-1])
    p = np.linalg.solve(S, x[..., None])[..., 0]  # S p = x
    beta = 1.0 + w * np.cumsum(p * p, axis=-1)  # β_1 … β_n
    if not np.all(beta > 0.0):
        raise np.linalg.LinAlgError(
            "cholupdate: the downdate would make the matrix not positive definite"
        )
    beta_prev = np.concatenate([np.ones_like(beta[..., :1]), beta[..., :-1]], axis=-1)
    col = w * p / np.sqrt(beta * beta_prev)  # (..., n): factor of column j
    L = np.tril(p[..., :, None] * col[..., None, :], -1)
    idx = np.arange(n)
    L[..., idx, idx] = np.sqrt(beta / beta_prev)
    return S @ L
