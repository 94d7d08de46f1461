"""Immutable beliefs the filters pass around.

:class:`Gaussian` is the belief of every Kalman-type filter. The square-root filters
also carry the lower Cholesky factor ``chol`` of ``cov`` so that they never
re-factorize P between steps; the other filters leave it ``None``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from formation_env.kinematics import wrap_angle

__all__ = ["Gaussian", "angle_residual"]


@dataclasses.dataclass(frozen=True)
class Gaussian:
    """A batch of Gaussian beliefs ``N(mean, cov)``.

    Attributes:
        mean: Means, shape (..., n), in the model's state units.
        cov: Covariances, shape (..., n, n), symmetric positive definite.
        chol: Lower Cholesky factors with ``chol @ chol.T == cov``, shape (..., n, n),
            or ``None`` if the filter does not keep one.
    """

    mean: NDArray[np.float64]
    cov: NDArray[np.float64]
    chol: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        mean, cov = self.mean, self.cov
        if mean.ndim < 1 or cov.shape != mean.shape + mean.shape[-1:]:
            raise ValueError(
                f"Gaussian.cov must have shape mean.shape + (n,) = "
                f"{mean.shape + mean.shape[-1:]}, got mean {mean.shape}, cov {cov.shape}"
            )
        if self.chol is not None and self.chol.shape != cov.shape:
            raise ValueError(
                f"Gaussian.chol must have the shape of cov {cov.shape}, got {self.chol.shape}"
            )

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch axes of the belief."""
        return self.mean.shape[:-1]

    @property
    def var(self) -> NDArray[np.float64]:
        """Diagonal of ``cov``, shape (..., n)."""
        return np.diagonal(self.cov, axis1=-2, axis2=-1).copy()


def angle_residual(x: NDArray, ref: NDArray, angles: tuple[int, ...]) -> NDArray:
    """``x − ref`` with the entries ``angles`` wrapped by
    :func:`~formation_env.kinematics.wrap_angle`; shapes broadcast to (..., n).

    The spread of a mixture's components (IMM modes, particles) about a mean.
    """
    d = x - ref
    for i in angles:
        d[..., i] = wrap_angle(d[..., i])
    return d
