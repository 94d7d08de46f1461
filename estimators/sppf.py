"""Batched sigma-point particle filter (thesis Sec. 4.5; van der Merwe et al. 2000).

Written here: filterpy has no SPPF, and its ``systematic_resample`` draws from the
global ``np.random``; this module takes a seeded ``np.random.Generator`` and resamples
a whole batch at once.

The belief is a Gaussian mixture: particle ``i`` is ``N(x_i, P_i)`` with weight
``w_i``. Predict runs one UKF prediction per particle (batched: the particle axis is
a batch axis), giving ``N(x̄_i, P̄_i)``. Update runs the per-particle UKF update,
samples each particle from that posterior (the proposal ``q_i = N(x̂_i, P̂_i)``),
weighs it by ``p(z|x_i) N(x_i; x̄_i, P̄_i) / q_i(x_i)`` and resamples systematically;
each particle keeps its UKF covariance ``P̂_i`` (van der Merwe's SPPF). The leader's
process noise is rank 2 (it enters through ``W``), so the point transition density
``p(x | x_prev)`` is singular; the weights use each particle's predicted Gaussian
instead. The reported ``cov`` is the mixture's, ``Σ w_i (P_i + d_i d_iᵀ)``: it counts
the posterior spread in both terms and is conservative (NEES below n), which also
keeps the filter alive when the model's process noise is far too small (the thesis's
noise on a manoeuvring leader).

``regularization="liu_west"`` instead gives every particle the kernel ``h² Σ`` of the
weighted proposal mixture's covariance Σ and shrinks the particles toward its mean by
``√(1 − h²)`` (Liu & West 2001): a consistent mixture (NEES ≈ n with well-tuned
noise) that collapses, like any particle filter, when the noise is badly mis-tuned.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators._base import (
    Innovation,
    UpdateFromInnovation,
    check_array,
    check_covariance,
    check_dt,
    check_innovation,
    check_mask,
    follower_aux,
    innovation_stats,
)
from estimators.gaussian import Gaussian, angle_residual
from estimators.models import StateSpaceModel
from estimators.ukf import UKF

#: σ floor of the particle kernels [state units], keeping P_i positive definite.
_KERNEL_FLOOR = 1e-6

__all__ = ["SPPF", "ParticleBelief", "systematic_resample"]


@dataclasses.dataclass(frozen=True)
class ParticleBelief:
    """A weighted Gaussian mixture of particles.

    Attributes:
        particles: Component means, shape (..., N, n).
        covs: Component covariances, shape (..., N, n, n).
        log_w: Normalized log weights, shape (..., N).
        angles: Angular state indices (for the circular mean).
    """

    particles: NDArray[np.float64]
    covs: NDArray[np.float64]
    log_w: NDArray[np.float64]
    angles: tuple[int, ...] = ()

    @property
    def weights(self) -> NDArray[np.float64]:
        """Normalized weights, shape (..., N)."""
        return np.exp(self.log_w)

    @property
    def mean(self) -> NDArray[np.float64]:
        """Mixture mean, circular for angles, shape (..., n)."""
        return _cloud_mean(self.particles, self.weights, self.angles)

    @property
    def cov(self) -> NDArray[np.float64]:
        """Mixture covariance ``Σ w_i (P_i + d_i d_iᵀ)``, shape (..., n, n)."""
        w = self.weights
        d = angle_residual(self.particles, self.mean[..., None, :], self.angles)
        return np.einsum("...k,...ki,...kj->...ij", w, d, d) + np.einsum(
            "...k,...kij->...ij", w, self.covs
        )

    @property
    def var(self) -> NDArray[np.float64]:
        """Diagonal of :attr:`cov`, shape (..., n)."""
        return np.diagonal(self.cov, axis1=-2, axis2=-1).copy()


def _cloud_mean(x: NDArray, w: NDArray, angles: tuple[int, ...]) -> NDArray:
    """Weighted mean of x (..., N, n), angles by ``atan2(Σ w sin, Σ w cos)``."""
    m = np.einsum("...k,...kn->...n", w, x)
    for i in angles:
        a = x[..., i]
        m[..., i] = np.arctan2((w * np.sin(a)).sum(-1), (w * np.cos(a)).sum(-1))
    return m


def systematic_resample(log_w: NDArray, rng: np.random.Generator) -> NDArray[np.intp]:
    """Systematic resampling of a batch of weight vectors with one offset each.

    Args:
        log_w: Normalized log weights, shape (..., N).
        rng: Generator for the offsets u ~ U[0, 1/N).

    Returns:
        Indices, shape (..., N), into the last axis.
    """
    batch, N = log_w.shape[:-1], log_w.shape[-1]
    flat = np.exp(log_w.reshape(-1, N))
    cw = np.cumsum(flat, axis=-1)
    cw /= cw[:, -1:]
    B = cw.shape[0]
    u = (rng.random((B, 1)) + np.arange(N)) / N
    # one searchsorted over the whole batch: row b lives in [b, b+1)
    offs = np.arange(B)[:, None]
    cw[:, -1] = 1.0
    idx = np.searchsorted((cw + offs).ravel(), (u + offs).ravel(), side="right")
    idx = np.minimum(idx.reshape(B, N) - offs * N, N - 1)
    return idx.reshape((*batch, N))


def _log_normal(r: NDArray, P: NDArray) -> NDArray:
    """``log N(r; 0, P)`` for r (..., n), P (..., n, n)."""
    L = np.linalg.cholesky(P)
    y = np.linalg.solve(L, r[..., None])[..., 0]
    logdet = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)
    return -0.5 * ((y**2).sum(-1) + logdet + r.shape[-1] * np.log(2.0 * np.pi))


def _take(a: NDArray, idx: NDArray) -> NDArray:
    """``a[..., idx, ...]`` along the particle axis (axis ``idx.ndim - 1``)."""
    extra = a.ndim - idx.ndim
    return np.take_along_axis(a, idx.reshape(idx.shape + (1,) * extra), axis=idx.ndim - 1)


class SPPF(UpdateFromInnovation[ParticleBelief]):
    """Sigma-point particle filter with a per-particle UKF proposal.

    Args:
        model: State-space model.
        dt: Sampling period [s].
        n_particles: Particles per filter.
        rng: Seed or ``np.random.Generator`` (consumed by sampling and resampling).
        regularization: ``"none"`` (particles keep their UKF covariance) or
            ``"liu_west"`` (kernel-smoothed mixture).
        bandwidth: Liu–West kernel bandwidth h in (0, 1); None: the Gaussian-optimal
            ``(4 / (N (n + 2)))^(1 / (n + 4))``.
        alpha, beta, kappa: Sigma points of the per-particle UKF.
    """

    name = "sppf"

    def __init__(
        self,
        model: StateSpaceModel,
        dt: float,
        *,
        n_particles: int = 100,
        rng: int | np.random.Generator | None = 0,
        regularization: str = "none",
        bandwidth: float | None = None,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
    ) -> None:
        if not (isinstance(n_particles, int) and n_particles >= 2):
            raise ValueError(f"n_particles must be an int >= 2, got {n_particles!r}")
        n = model.dim_x
        h = (4.0 / (n_particles * (n + 2))) ** (1.0 / (n + 4)) if bandwidth is None else bandwidth
        if not (isinstance(h, (int, float)) and 0.0 < h < 1.0):
            raise ValueError(f"bandwidth must be in (0, 1), got {bandwidth!r}")
        if regularization not in ("none", "liu_west"):
            raise ValueError(f"regularization must be 'none' or 'liu_west', got {regularization!r}")
        self.model = model
        self.dt = check_dt(dt)
        self.n_particles = n_particles
        self.regularization = regularization
        self.bandwidth = float(h)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._ukf = UKF(self.model, dt, alpha=alpha, beta=beta, kappa=kappa)

    def __repr__(self) -> str:
        return f"SPPF(dt={self.dt}, n_particles={self.n_particles})"

    def initial_belief(self, mean: ArrayLike, cov: ArrayLike) -> ParticleBelief:
        """Draw ``n_particles`` from ``N(mean (..., n), cov (..., n, n))``, kernel-smoothed."""
        n, N = self.model.dim_x, self.n_particles
        mean = check_array("mean", mean, (n,))
        cov, L = check_covariance(cov, n, mean.shape[:-1])
        eps = self.rng.standard_normal((*mean.shape[:-1], N, n))
        parts = self.model.x_wrap(mean[..., None, :] + np.einsum("...ij,...kj->...ki", L, eps))
        if self.regularization == "liu_west":
            return self._regularize(parts)
        covs = np.broadcast_to(cov[..., None, :, :], (*parts.shape, n)).copy()
        return ParticleBelief(
            parts, covs, np.full(parts.shape[:-1], -np.log(N)), self.model.x_angles
        )

    def predict(self, belief: ParticleBelief) -> ParticleBelief:
        """Per-particle UKF prediction ``N(x_i, P_i) -> N(x̄_i, P̄_i)``."""
        g = self._ukf.predict(Gaussian(belief.particles, belief.covs))
        return ParticleBelief(g.mean, g.cov, belief.log_w, belief.angles)

    def _regularize(
        self,
        x: NDArray,
        log_w: NDArray | None = None,
        idx: NDArray | None = None,
        prop: Gaussian | None = None,
    ) -> ParticleBelief:
        """Weighted cloud -> equal-weight Liu–West kernel mixture with the cloud's moments.

        The moments (m, Σ) are those of the weighted proposal mixture
        ``Σ w_i N(x̂_i, P̂_i)`` when ``prop`` is given (Rao–Blackwellized: less noisy
        than the samples, and never collapsing below a UKF posterior when the weights
        degenerate), else of the samples ``x``. The resampled particles ``x[idx]``
        shrink toward m by ``√(1 − h²)`` and get kernels ``h² Σ``.

        Args:
            x: Samples, shape (..., N, n).
            log_w: Their normalized log weights (..., N); None: equal.
            idx: Resampling indices (..., N); None: keep x.
            prop: Proposals the samples came from, mean (..., N, n).
        """
        mdl, N, h = self.model, self.n_particles, self.bandwidth
        w = np.full(x.shape[:-1], 1.0 / N) if log_w is None else np.exp(log_w)
        centres = x if prop is None else prop.mean
        m = _cloud_mean(centres, w, mdl.x_angles)
        dc = angle_residual(centres, m[..., None, :], mdl.x_angles)
        Sigma = np.einsum("...k,...ki,...kj->...ij", w, dc, dc)
        if prop is not None:
            Sigma = Sigma + np.einsum("...k,...kij->...ij", w, prop.cov)
        P = h**2 * Sigma + _KERNEL_FLOOR**2 * np.eye(x.shape[-1])
        d = angle_residual(x if idx is None else _take(x, idx), m[..., None, :], mdl.x_angles)
        parts = mdl.x_wrap(m[..., None, :] + np.sqrt(1.0 - h**2) * d)
        covs = np.broadcast_to(P[..., None, :, :], parts.shape + parts.shape[-1:]).copy()
        return ParticleBelief(parts, covs, np.full(parts.shape[:-1], -np.log(N)), mdl.x_angles)

    def _innovate(
        self,
        b: ParticleBelief,
        z: ArrayLike,
        follower_pose: ArrayLike | None,
        mask: ArrayLike | None,
    ) -> tuple[ParticleBelief, Innovation]:
        """The update of particles (..., N, n); its innovation is the particle mean's."""
        mdl = self.model
        batch = b.particles.shape[:-2]
        z = np.asarray(z, dtype=float)
        m = check_mask(mask, batch)
        z = check_array("z", np.where(m[..., None], z, 0.0), (mdl.dim_z,))
        aux = follower_aux(mdl, follower_pose, batch)
        z = np.broadcast_to(z, (*batch, mdl.dim_z))
        aux = np.broadcast_to(aux, (*batch, mdl.dim_aux))
        return self._commit(b, z, aux, m)

    def _commit(
        self, b: ParticleBelief, z: NDArray, aux: NDArray, mask: NDArray
    ) -> tuple[ParticleBelief, Innovation]:
        """Proposal, sampling, weighing, resampling and regularization of one update."""
        mdl, N = self.model, self.n_particles
        prior = Gaussian(b.particles, b.covs)
        zp, ap = z[..., None, :], aux[..., None, :]
        # innovation of the mixture (for NIS): spread of h(x̄_i) plus the mean H P̄ Hᵀ
        w = b.weights
        zhat = mdl.hx(b.mean, aux)
        d = mdl.z_residual(mdl.hx(b.particles, ap), zhat[..., None, :])
        H = mdl.H_jac(b.mean, aux)
        Pbar = np.einsum("...k,...kij->...ij", w, b.covs)
        S = np.einsum("...k,...ki,...kj->...ij", w, d, d) + H @ Pbar @ np.swapaxes(H, -1, -2)
        innov = innovation_stats(mdl.z_residual(z, zhat), S + mdl.R, mask.copy())
        check_innovation(innov.nu, innov.S, z, mask)  # before the weights could overflow
        prop = self._ukf.update(prior, zp, ap, mask[..., None])
        # sample x_i ~ q_i and weigh
        L = np.linalg.cholesky(prop.cov)
        step = np.einsum("...ij,...j->...i", L, self.rng.standard_normal(prop.mean.shape))
        x = mdl.x_wrap(prop.mean + step)
        log_q = _log_normal(step, prop.cov)
        log_p = _log_normal(mdl.x_residual(x, prior.mean), prior.cov)
        r = mdl.z_residual(zp, mdl.hx(x, ap))
        log_lik = _log_normal(r, np.broadcast_to(mdl.R, (*r.shape, r.shape[-1])))
        log_w = b.log_w + log_p - log_q + log_lik
        log_w = log_w - np.logaddexp.reduce(log_w, axis=-1, keepdims=True)
        idx = systematic_resample(log_w, self.rng)
        if self.regularization == "liu_west":
            post = self._regularize(x, log_w, idx, prop)
        else:
            post = ParticleBelief(
                _take(x, idx), _take(prop.cov, idx), np.full(log_w.shape, -np.log(N)), b.angles
            )
        if not mask.all():  # unmeasured elements keep their prior
            keep = ~mask
            post = ParticleBelief(
                np.where(keep[..., None, None], b.particles, post.particles),
                np.where(keep[..., None, None, None], b.covs, post.covs),
                np.where(keep[..., None], b.log_w, post.log_w),
                b.angles,
            )
        return post, innov
