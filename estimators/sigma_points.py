"""Batched sigma-point sets, weights and angle-aware moments.

Written here because filterpy's ``MerweScaledSigmaPoints`` and
``spherical_radial_sigmas`` generate points for one filter at a time. Point order
matches filterpy: ``X_0 = x̄``, ``X_i = x̄ + c S_{:,i}``, ``X_{n+i} = x̄ − c S_{:,i}``
(cubature sets omit ``X_0``), where ``S`` is the lower Cholesky factor of P.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from formation_env.kinematics import wrap_angle

_TWO_PI = 2.0 * np.pi

__all__ = [
    "SigmaSet",
    "cdkf_set",
    "cubature_set",
    "merwe_set",
    "outer_sum",
    "points",
    "weighted_mean",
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


def points(mean: NDArray, S: NDArray, sset: SigmaSet) -> NDArray:
    """Sigma points of ``N(mean, S Sᵀ)``.

    Args:
        mean: Means, shape (..., n).
        S: Lower Cholesky factors, shape (..., n, n).
        sset: The point set.

    Returns:
        Points, shape (..., k, n): centre (if any), then ``+c S`` columns, then ``−c S``.
    """
    off = sset.c * np.swapaxes(S, -1, -2)  # row i = c S[:, i]
    parts = [mean[..., None, :] + off, mean[..., None, :] - off]
    if sset.center:
        parts.insert(0, mean[..., None, :])
    return np.concatenate(parts, axis=-2)


def weighted_mean(Y: NDArray, W: NDArray, angles: tuple[int, ...] = ()) -> NDArray:
    """Weighted mean of points with circular means for the angular entries.

    Angles are averaged as residuals about the first point,
    ``ā = a_0 + Σ W_i wrap(a_i − a_0)``, then wrapped: exact for any spread below π
    and, unlike ``atan2(Σ W sin, Σ W cos)``, unbiased for the negative centre
    weights of small-α sets. Non-angular entries are the plain weighted sum.

    Args:
        Y: Points, shape (..., k, n).
        W: Weights, shape (k,), summing to 1.
        angles: Angular indices.

    Returns:
        Means, shape (..., n).
    """
    m = W @ Y
    for i in angles:
        ref = Y[..., 0, i]
        d = Y[..., i] - ref[..., None]
        d -= _TWO_PI * np.round(d / _TWO_PI)  # wrap the residuals to [-π, π]
        m[..., i] = wrap_angle(ref + d @ W)
    return m


def outer_sum(W: NDArray, A: NDArray, B: NDArray) -> NDArray:
    """``Σ_k W_k A_k B_kᵀ`` for points A (..., k, n), B (..., k, m) -> (..., n, m)."""
    return np.swapaxes(A * W[:, None], -1, -2) @ B
