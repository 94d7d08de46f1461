"""Batched interacting multiple model estimator (filterpy ``IMMEstimator``'s recursion).

filterpy's ``IMMEstimator`` mixes a list of single filters in Python loops; this is the
same recursion (Bar-Shalom's IMM: mixing, mode-matched filtering, mode-probability
update) over leading batch axes, with any of our Gaussian filters as mode filters. The
modes :func:`estimators.make_filter` builds are Eq. 4.1's constant-turn-rate model at
three angular-acceleration noises (:data:`estimators.factory.IMM_MODES`): a leader that
holds its turn rate, and two that change it slowly or fast (thesis Table 4.x,
``vc_wd``, ``vd_wd``).

Unlike filterpy, the belief keeps the *predicted* mode probabilities ``c̄ = μ M``
after a predict, so a missing measurement (predict-only step) mixes correctly next
time; with a measurement every step the two are identical.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators._base import Innovation, KalmanFilterBase, UpdateFromInnovation, innovation_stats
from estimators.gaussian import Gaussian, angle_residual
from formation_env.kinematics import wrap_angle

__all__ = ["IMM", "IMMBelief"]


@dataclasses.dataclass(frozen=True)
class IMMBelief:
    """Mode-conditioned Gaussians and mode probabilities.

    Attributes:
        modes: Per-mode beliefs, mean (..., M, n), cov (..., M, n, n).
        mu: Mode probabilities, shape (..., M), summing to 1.
        angles: Angular state indices.
    """

    modes: Gaussian
    mu: NDArray[np.float64]
    angles: tuple[int, ...] = ()

    @property
    def mean(self) -> NDArray[np.float64]:
        """Combined mean ``Σ μ_j x_j`` (angles about mode 0), shape (..., n)."""
        return _mix_mean(self.modes.mean, self.mu, self.angles)

    @property
    def cov(self) -> NDArray[np.float64]:
        """Combined covariance ``Σ μ_j (P_j + d_j d_jᵀ)``, shape (..., n, n)."""
        return _mix_cov(self.modes.mean, self.modes.cov, self.mu, self.mean, self.angles)

    @property
    def var(self) -> NDArray[np.float64]:
        """Diagonal of :attr:`cov`, shape (..., n)."""
        return np.diagonal(self.cov, axis1=-2, axis2=-1).copy()


def _mix_mean(x: NDArray, w: NDArray, angles: tuple[int, ...]) -> NDArray:
    """``Σ_j w_j x_j`` over axis -2 of x (..., M, n), w (..., M); angles about mode 0."""
    ref = x[..., :1, :]
    m = ref[..., 0, :] + np.einsum("...j,...jn->...n", w, angle_residual(x, ref, angles))
    for i in angles:
        m[..., i] = wrap_angle(m[..., i])
    return m


def _mix_cov(x: NDArray, P: NDArray, w: NDArray, m: NDArray, angles: tuple[int, ...]) -> NDArray:
    d = angle_residual(x, m[..., None, :], angles)
    return np.einsum("...j,...jab->...ab", w, P + d[..., :, None] * d[..., None, :])


class IMM(UpdateFromInnovation[IMMBelief]):
    """IMM over mode filters sharing one state space.

    Args:
        filters: Mode-matched filters (Gaussian, without square-root state), M ≥ 2.
        transition: Mode transition matrix ``M[i, j] = P(mode j | mode i)``, (M, M).
        mu0: Initial mode probabilities, shape (M,).
    """

    name = "imm"

    def __init__(
        self,
        filters: Sequence[KalmanFilterBase],
        transition: ArrayLike,
        mu0: ArrayLike | None = None,
    ) -> None:
        Mn = len(filters)
        if Mn < 2:
            raise ValueError(f"IMM needs at least two mode filters, got {Mn}")
        T = np.asarray(transition, dtype=float)
        if T.shape != (Mn, Mn) or np.any(T < 0) or not np.allclose(T.sum(1), 1.0):
            raise ValueError(f"transition must be a ({Mn}, {Mn}) row-stochastic matrix, got {T!r}")
        mu = np.full(Mn, 1.0 / Mn) if mu0 is None else np.asarray(mu0, dtype=float)
        if mu.shape != (Mn,) or np.any(mu < 0) or mu.sum() <= 0:
            raise ValueError(f"mu0 must be {Mn} non-negative probabilities, got {mu0!r}")
        self.filters = tuple(filters)
        self.transition = T
        self.mu0 = mu / mu.sum()
        self.model = filters[0].model
        self.dt = filters[0].dt

    def __repr__(self) -> str:
        return f"IMM({[f.name for f in self.filters]}, transition={self.transition.tolist()})"

    def initial_belief(self, mean: ArrayLike, cov: ArrayLike) -> IMMBelief:
        """Every mode starts at ``N(mean (..., n), cov (..., n, n))``, μ = ``mu0``."""
        g = self.filters[0].initial_belief(mean, cov)
        Mn = len(self.filters)
        modes = Gaussian(
            np.repeat(g.mean[..., None, :], Mn, axis=-2),
            np.repeat(g.cov[..., None, :, :], Mn, axis=-3),
        )
        mu = np.broadcast_to(self.mu0, (*g.mean.shape[:-1], Mn)).copy()
        return IMMBelief(modes, mu, self.model.x_angles)

    def predict(self, belief: IMMBelief) -> IMMBelief:
        """Mixing (interaction) and mode-matched prediction.

        ``c̄_j = Σ_i M_ij μ_i``, ``ω_ij = M_ij μ_i / c̄_j``, ``x_j⁰ = Σ_i ω_ij x_i``,
        ``P_j⁰ = Σ_i ω_ij (P_i + (x_i − x_j⁰)(…)ᵀ)``, then each filter predicts.
        """
        x, P, mu, ang = belief.modes.mean, belief.modes.cov, belief.mu, belief.angles
        cbar = mu @ self.transition  # (..., M)
        omega = self.transition * mu[..., :, None] / cbar[..., None, :]  # (..., i, j)
        means, covs = [], []
        for j, f in enumerate(self.filters):
            w = omega[..., :, j]
            x0 = _mix_mean(x, w, ang)
            P0 = _mix_cov(x, P, w, x0, ang)
            g = f.predict(Gaussian(x0, P0))
            means.append(g.mean)
            covs.append(g.cov)
        return IMMBelief(Gaussian(np.stack(means, -2), np.stack(covs, -3)), cbar, ang)

    def _innovate(
        self, b: IMMBelief, z: ArrayLike, follower_pose: ArrayLike | None, mask: ArrayLike | None
    ) -> tuple[IMMBelief, Innovation]:
        """Each mode's update, μ from their likelihoods; the innovation is μ-weighted."""
        means, covs, lls, nus, Ss = [], [], [], [], []
        for j, f in enumerate(self.filters):
            g = Gaussian(b.modes.mean[..., j, :], b.modes.cov[..., j, :, :])
            post, inn = f.update_with_innovation(g, z, follower_pose, mask)
            assert inn is not None  # z is not None here
            measured = inn.mask
            means.append(post.mean)
            covs.append(post.cov)
            lls.append(inn.log_likelihood)
            nus.append(inn.nu)
            Ss.append(inn.S)
        ll = np.stack(lls, -1)
        lost = measured & ~np.isfinite(ll).any(axis=-1)
        if lost.any():  # no mode explains z: μ would be 0/0
            idx = tuple(int(i) for i in np.argwhere(lost)[0])
            zz = np.broadcast_to(np.asarray(z, dtype=float), (*lost.shape, self.model.dim_z))
            where = f"z[{', '.join(map(str, idx))}]" if idx else "z"
            raise ValueError(
                f"{where} = {zz[idx].tolist()} has zero likelihood under every IMM mode "
                "(its NIS overflows)"
            )
        logp = np.log(b.mu) + ll
        mu = np.exp(logp - np.logaddexp.reduce(logp, axis=-1, keepdims=True))
        mu = np.where(measured[..., None], mu, b.mu)
        nu = np.einsum("...j,...jm->...m", b.mu, np.stack(nus, -2))
        S = np.einsum("...j,...jab->...ab", b.mu, np.stack(Ss, -3))
        post_b = IMMBelief(Gaussian(np.stack(means, -2), np.stack(covs, -3)), mu, b.angles)
        return post_b, innovation_stats(nu, S, measured)
