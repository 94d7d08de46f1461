"""Batched sigma-point particle filter (thesis Sec. 4.5; van der Merwe et al. 2000).

Written here: filterpy has no SPPF, and its ``systematic_resample`` draws from the
global ``np.random``; this module takes a seeded ``np.random.Generator`` and resamples
a whole batch at once.

Each particle carries a Gaussian ``N(x_i, P_i)``. Predict runs one UKF prediction
per particle (batched: the particle axis is a batch axis), giving ``N(x̄_i, P̄_i)``.
Update runs the per-particle UKF update, samples each particle from that posterior
(the proposal ``q_i = N(x̂_i, P̂_i)``), weighs it by
``p(z|x_i) N(x_i; x̄_i, P̄_i) / q_i(x_i)`` and resamples systematically, particles
keeping their ``P̂_i``. The prior density is each particle's predicted Gaussian
rather than the point transition ``p(x | x_prev)``: the leader's process noise is
rank 2 (it enters through ``W``), so the point transition density is singular.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators._base import Innovation, check_array, innovation_stats
from estimators.gaussian import Gaussian
from estimators.models import StateSpaceModel
from estimators.ukf import UKF
from formation_env.kinematics import wrap_angle

__all__ = ["SPPF", "ParticleBelief", "systematic_resample"]


@dataclasses.dataclass(frozen=True)
class ParticleBelief:
    """Weighted particles, each with its own Gaussian proposal state.

    Attributes:
        particles: Particle states, shape (..., N, n) (after a predict: the
            per-particle predicted means).
        covs: Per-particle covariances, shape (..., N, n, n).
        log_w: Normalized log weights, shape (..., N).
        q_acc: Process noise accumulated by predictions since the last update,
            shape (..., n, n) (zero for a posterior): the particles are then the
            noise-free propagated means and ``cov`` adds it.
        angles: Angular state indices (for the circular mean).
    """

    particles: NDArray[np.float64]
    covs: NDArray[np.float64]
    log_w: NDArray[np.float64]
    q_acc: NDArray[np.float64] | None = None
    angles: tuple[int, ...] = ()

    @property
    def weights(self) -> NDArray[np.float64]:
        """Normalized weights, shape (..., N)."""
        return np.exp(self.log_w)

    @property
    def mean(self) -> NDArray[np.float64]:
        """Weighted mean, circular for angles, shape (..., n)."""
        w = self.weights
        m = np.einsum("...k,...kn->...n", w, self.particles)
        for i in self.angles:
            a = self.particles[..., i]
            m[..., i] = np.arctan2((w * np.sin(a)).sum(-1), (w * np.cos(a)).sum(-1))
        return m

    @property
    def cov(self) -> NDArray[np.float64]:
        """Weighted spread of the particles plus ``q_acc``, shape (..., n, n)."""
        w = self.weights
        d = self.particles - self.mean[..., None, :]
        for i in self.angles:
            d[..., i] = wrap_angle(d[..., i])
        P = np.einsum("...k,...ki,...kj->...ij", w, d, d)
        if self.q_acc is not None:
            P = P + self.q_acc
        return P

    @property
    def var(self) -> NDArray[np.float64]:
        """Diagonal of :attr:`cov`, shape (..., n)."""
        return np.diagonal(self.cov, axis1=-2, axis2=-1).copy()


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


class SPPF:
    """Sigma-point particle filter with a per-particle UKF proposal.

    Args:
        model: State-space model.
        dt: Sampling period [s].
        n_particles: Particles per filter.
        rng: Seed or ``np.random.Generator`` (consumed by sampling and resampling).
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
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
    ) -> None:
        if not (isinstance(n_particles, int) and n_particles >= 2):
            raise ValueError(f"n_particles must be an int >= 2, got {n_particles!r}")
        self.model = model
        self.dt = float(dt)
        self.n_particles = n_particles
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._ukf = UKF(self.model, dt, alpha=alpha, beta=beta, kappa=kappa)

    def __repr__(self) -> str:
        return f"SPPF(dt={self.dt}, n_particles={self.n_particles})"

    def initial_belief(self, mean: ArrayLike, cov: ArrayLike) -> ParticleBelief:
        """Draw ``n_particles`` from ``N(mean (..., n), cov (..., n, n))``."""
        n, N = self.model.dim_x, self.n_particles
        mean = check_array("mean", mean, (n,))
        cov = np.broadcast_to(check_array("cov", cov, (n, n)), (*mean.shape, n))
        L = np.linalg.cholesky(cov)
        eps = self.rng.standard_normal((*mean.shape[:-1], N, n))
        parts = self.model.x_wrap(mean[..., None, :] + np.einsum("...ij,...kj->...ki", L, eps))
        covs = np.broadcast_to(cov[..., None, :, :], (*parts.shape, n)).copy()
        log_w = np.full(parts.shape[:-1], -np.log(N))
        return ParticleBelief(parts, covs, log_w, None, self.model.x_angles)

    def predict(self, belief: ParticleBelief) -> ParticleBelief:
        """Per-particle UKF prediction ``N(x_i, P_i) -> N(x̄_i, P̄_i)``."""
        mdl, dt = self.model, self.dt
        g = self._ukf.predict(Gaussian(belief.particles, belief.covs))
        m = belief.mean
        Q = mdl.Q(m, dt)
        if belief.q_acc is not None:  # carry earlier predict-only noise forward (1st order)
            G = mdl.F_jac(m, dt)
            Q = Q + G @ belief.q_acc @ np.swapaxes(G, -1, -2)
        return ParticleBelief(g.mean, g.cov, belief.log_w, Q, belief.angles)

    def update(
        self,
        belief: ParticleBelief,
        z: ArrayLike | None,
        follower_pose: ArrayLike | None = None,
        mask: ArrayLike | None = None,
    ) -> ParticleBelief:
        """Weigh by the measurement and resample; ``z=None`` keeps the belief."""
        return self.update_with_innovation(belief, z, follower_pose, mask)[0]

    def update_with_innovation(
        self,
        belief: ParticleBelief,
        z: ArrayLike | None,
        follower_pose: ArrayLike | None = None,
        mask: ArrayLike | None = None,
    ) -> tuple[ParticleBelief, Innovation | None]:
        """As :meth:`update`, also returning the innovation of the particle mean.

        Args:
            belief: Prior, particles (..., N, n).
            z: Measurements (..., m) or ``None``.
            follower_pose: Measuring robot's pose, broadcastable to (..., 3).
            mask: Optional bool (...): False keeps that element predict-only.

        Raises:
            ValueError: If ``z`` or ``follower_pose`` holds NaN in a measured element.
        """
        if z is None:
            return belief, None
        mdl = self.model
        batch = belief.particles.shape[:-2]
        z = np.asarray(z, dtype=float)
        m = np.ones(batch, bool) if mask is None else np.broadcast_to(np.asarray(mask, bool), batch)
        z = check_array("z", np.where(m[..., None], z, 0.0), (mdl.dim_z,))
        if follower_pose is None:
            raise ValueError("follower_pose (..., 3) is required by the SPPF update")
        aux = check_array("follower_pose", follower_pose, (mdl.dim_aux,))
        z = np.broadcast_to(z, (*batch, mdl.dim_z))
        aux = np.broadcast_to(aux, (*batch, mdl.dim_aux))
        post, innov = self._commit(belief, z, aux, m)
        return post, innov

    def _commit(
        self, b: ParticleBelief, z: NDArray, aux: NDArray, mask: NDArray
    ) -> tuple[ParticleBelief, Innovation]:
        """Proposal, sampling, weighing and resampling of one update."""
        mdl, N = self.model, self.n_particles
        prior = Gaussian(b.particles, b.covs)
        zp, ap = z[..., None, :], aux[..., None, :]
        prop = self._ukf.update(prior, zp, ap, mask[..., None])
        # innovation of the particle cloud, for NIS
        zhat = mdl.hx(b.mean, aux)
        d = mdl.z_residual(mdl.hx(b.particles, ap), zhat[..., None, :])
        S = np.einsum("...k,...ki,...kj->...ij", b.weights, d, d) + mdl.R
        if b.q_acc is not None:
            H = mdl.H_jac(b.mean, aux)
            S = S + H @ b.q_acc @ np.swapaxes(H, -1, -2)
        innov = innovation_stats(mdl.z_residual(z, zhat), S, mask.copy())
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
        post = ParticleBelief(
            _take(x, idx), _take(prop.cov, idx), np.full(log_w.shape, -np.log(N)), None, b.angles
        )
        if not mask.all():  # unmeasured elements keep their prior
            keep = ~mask
            post = ParticleBelief(
                np.where(keep[..., None, None], b.particles, post.particles),
                np.where(keep[..., None, None, None], b.covs, post.covs),
                np.where(keep[..., None], b.log_w, post.log_w),
                None if b.q_acc is None else np.where(keep[..., None, None], b.q_acc, 0.0),
                b.angles,
            )
        return post, innov
