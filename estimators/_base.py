"""Shared shape of every filter: configuration only, beliefs in, beliefs out."""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any, Generic, TypeVar

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.gaussian import Gaussian
from estimators.linalg import floor_eigenvalues
from estimators.models import StateSpaceModel
from estimators.sigma_points import SigmaSet, cdkf_set, merwe_set

__all__ = [
    "MAX_DT",
    "MAX_INNOVATION_SIGMAS",
    "SYMMETRY_RTOL",
    "CentralDifferenceStep",
    "Innovation",
    "KalmanFilterBase",
    "MerweScaling",
    "SigmaPointFilter",
    "check_array",
    "check_covariance",
    "check_dt",
    "check_innovation",
    "check_mask",
    "follower_aux",
]


@dataclasses.dataclass(frozen=True)
class Innovation:
    """Innovation statistics of one update (NIS and likelihood computed on demand).

    Attributes:
        nu: Innovations ``z − ẑ`` (angles wrapped), shape (..., m).
        S: Innovation covariances, shape (..., m, m).
        mask: Which batch elements were updated, shape (...), bool.
    """

    nu: NDArray[np.float64]
    S: NDArray[np.float64]
    mask: NDArray[np.bool_]

    @functools.cached_property
    def nis(self) -> NDArray[np.float64]:
        """Normalized innovation squared ``νᵀ S⁻¹ ν``, shape (...)."""
        sol = np.linalg.solve(self.S, self.nu[..., None])[..., 0]
        return np.einsum("...i,...i->...", self.nu, sol)

    @functools.cached_property
    def log_likelihood(self) -> NDArray[np.float64]:
        """``log N(ν; 0, S)``, shape (...)."""
        _, logdet = np.linalg.slogdet(self.S)
        return -0.5 * (self.nis + logdet + self.nu.shape[-1] * np.log(2.0 * np.pi))


def innovation_stats(nu: NDArray, S: NDArray, mask: NDArray) -> Innovation:
    """Bundle innovations ``nu`` (..., m), covariances ``S`` (..., m, m) and ``mask``."""
    return Innovation(nu=nu, S=S, mask=mask)


def check_array(name: str, a: ArrayLike, last: tuple[int, ...]) -> NDArray[np.float64]:
    """Convert ``a`` to float and check its trailing shape and finiteness.

    Raises:
        ValueError: Naming ``name``, and the batch element and its values when one
            holds NaN or inf (for ``z``: how to pass a missing measurement), if the
            trailing shape is wrong or a value is not finite.
    """
    arr = np.asarray(a, dtype=float)
    k = len(last)
    if arr.ndim < k or arr.shape[arr.ndim - k :] != last:
        raise ValueError(
            f"{name} must have shape (..., {', '.join(map(str, last))}), got {arr.shape}"
        )
    if not np.isfinite(arr).all():  # one pass in the common case; then which one
        bad = ~np.isfinite(arr).reshape(*arr.shape[: arr.ndim - k], -1).all(axis=-1)
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f"{name}[{', '.join(map(str, idx))}]" if idx else name
        what = "NaN" if np.isnan(arr[idx]).any() else "inf"
        hint = (
            " (a measured element: pass mask=False for an element that was not measured, "
            "or z=None when nothing was)"
            if name == "z"
            else ""
        )
        raise ValueError(f"{where} contains {what}: {arr[idx].tolist()}{hint}")
    return arr


#: Longest sampling period a filter takes [s]: the leader model's process noise grows
#: as dt⁴ σ², and much longer steps take it and the predicted positions out of float range.
MAX_DT = 1e5


def check_dt(dt: object) -> float:
    """``dt`` as a float.

    Raises:
        ValueError: If ``dt`` is not a finite real number in (0, :data:`MAX_DT`].
    """
    value = math.nan
    if isinstance(dt, (int, float, np.integer, np.floating)) and not isinstance(dt, bool):
        try:
            value = float(dt)
        except OverflowError:  # an int beyond float range
            value = math.inf
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"dt must be a finite float > 0 [s], got {dt!r}")
    if value > MAX_DT:
        raise ValueError(f"dt must be <= {MAX_DT:g} [s], got {dt!r}")
    return value


def check_mask(mask: ArrayLike | None, batch: tuple[int, ...]) -> NDArray[np.bool_]:
    """The measured elements, shape ``batch`` (every one when ``mask`` is None).

    Raises:
        ValueError: If ``mask`` does not broadcast to the batch shape.
    """
    if mask is None:
        return np.ones(batch, dtype=bool)
    m = np.asarray(mask, dtype=bool)
    if m.shape != batch:
        try:
            m = np.broadcast_to(m, batch)
        except ValueError:
            raise ValueError(
                f"mask must broadcast to the batch shape {batch}, got shape {m.shape}"
            ) from None
    return m


#: Asymmetry of an initial covariance taken as rounding (and symmetrized away),
#: relative to its largest entry; beyond it ``initial_belief`` raises.
SYMMETRY_RTOL = 1e-9


def check_covariance(
    cov: ArrayLike, n: int, batch: tuple[int, ...]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A symmetric positive definite covariance per batch element, and its Cholesky factor.

    Args:
        cov: Covariances, shape (..., n, n) broadcastable to ``batch + (n, n)``.
        n: State dimension.
        batch: Batch shape of the belief.

    Returns:
        ``(cov, chol)``, shape ``batch + (n, n)`` each; ``cov`` exactly symmetric
        (``½ (P + Pᵀ)``: asymmetry within :data:`SYMMETRY_RTOL` is rounding).

    Raises:
        ValueError: If ``cov`` has the wrong shape, holds NaN/inf, is not symmetric, or
            is not positive definite (naming the first such batch element).
    """
    arr = check_array("cov", cov, (n, n))
    try:
        full = np.broadcast_to(arr, (*batch, n, n))
    except ValueError as e:
        raise ValueError(
            f"cov must broadcast to the batch shape {(*batch, n, n)}, got {arr.shape}"
        ) from e
    asym = np.abs(full - np.swapaxes(full, -1, -2)).max(axis=(-2, -1))
    scale = np.abs(full).max(axis=(-2, -1))
    bad = asym > SYMMETRY_RTOL * scale
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f"cov[{', '.join(map(str, idx))}]" if idx else "cov"
        raise ValueError(
            f"{where} must be symmetric, got max |P - Pᵀ| = {asym[idx]:.3g} for max |P| = "
            f"{scale[idx]:.3g}"
        )
    sym = 0.5 * (full + np.swapaxes(full, -1, -2))  # exact for a symmetric cov
    try:
        chol = np.linalg.cholesky(sym).astype(np.float64, copy=False)
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(sym)[..., 0]
        idx = tuple(int(i) for i in np.unravel_index(np.argmin(lam), lam.shape))
        where = f"cov[{', '.join(map(str, idx))}]" if idx else "cov"
        raise ValueError(
            f"{where} must be symmetric positive definite, its smallest eigenvalue is "
            f"{float(lam[idx]):.3g}"
        ) from None
    return sym, chol


#: Largest innovation, in standard deviations, an update takes. Further out a
#: measurement tells a float belief nothing: the posterior mean would move so far beyond
#: its spread that rounding leaves the covariance, or its factor, singular (from about
#: 1e14 σ), and from 1e154 σ the NIS and the log-likelihood overflow.
MAX_INNOVATION_SIGMAS = 1e8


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


def check_innovation(nu: NDArray, S: NDArray, z: NDArray, mask: NDArray) -> None:
    """Raise ``ValueError`` naming the first measured element of ``z`` whose update is
    undefined (an innovation covariance with a diagonal entry ≤ 0) or would overflow.

    A finite measurement can be far enough from the prediction (a range of 1e200 m)
    that its squared innovation is not a float: the NIS, the likelihood and, in the
    IMM and the SPPF, the weights would be inf or NaN from then on.

    Args:
        nu: Innovations, shape (..., m).
        S: Innovation covariances, shape (..., m, m).
        z: The measurements, shape (..., m).
        mask: Measured elements, shape (...).
    """
    m = nu.shape[-1]
    flat_nu = np.ascontiguousarray(nu, dtype=float).reshape(-1, m)
    flat_S = np.ascontiguousarray(S, dtype=float).reshape(-1, m, m)
    if innovations_ok(flat_nu, flat_S, MAX_INNOVATION_SIGMAS):
        return  # the common case: every element fine, measured or not (one compiled pass)
    var = np.diagonal(S, axis1=-2, axis2=-1)
    proper = (var > 0.0).all(axis=-1) | ~mask
    _refuse_first(proper, lambda idx, where: (
        f"the innovation covariance of {where} is not positive definite (diagonal "
        f"{var[idx].tolist()}), so the update is undefined; a sigma-point set with a "
        "negative centre weight (alpha < 1) can give this at a large spread"
    ))  # fmt: skip
    sd = np.sqrt(np.where(mask[..., None], var, 1.0))
    ok = (np.abs(nu) < MAX_INNOVATION_SIGMAS * sd).all(axis=-1) | ~mask
    _refuse_first(ok, lambda idx, where: (
        f"{where} = {z[idx].tolist()} is too far from the prediction to update on: its "
        f"innovation {nu[idx].tolist()} overflows the NIS (the measurement is far "
        "outside the model's scale)"
    ))  # fmt: skip


def _refuse_first(good: NDArray, message: Callable[[tuple[int, ...], str], str]) -> None:
    """Raise ``ValueError(message(index, name))`` at the first False of ``good``, if any:
    its index and its name in messages (``z[i, j]``)."""
    if good.all():
        return
    idx = tuple(int(i) for i in np.argwhere(~good)[0])
    raise ValueError(message(idx, f"z[{', '.join(map(str, idx))}]" if idx else "z"))


BeliefT = TypeVar("BeliefT")


class UpdateFromInnovation(Generic[BeliefT], abc.ABC):
    """``update`` and ``update_with_innovation`` for every filter (Gaussian, particle,
    IMM, filterpy backend); each filter implements :meth:`_innovate`.

    ``z=None`` (or ``mask`` False) keeps the belief.
    """

    def update(
        self,
        belief: BeliefT,
        z: ArrayLike | None,
        follower_pose: ArrayLike | None = None,
        mask: ArrayLike | None = None,
    ) -> BeliefT:
        """Measurement update; see :meth:`update_with_innovation`."""
        return self.update_with_innovation(belief, z, follower_pose, mask)[0]

    def update_with_innovation(
        self,
        belief: BeliefT,
        z: ArrayLike | None,
        follower_pose: ArrayLike | None = None,
        mask: ArrayLike | None = None,
    ) -> tuple[BeliefT, Innovation | None]:
        """Measurement update that also returns the innovation statistics.

        Args:
            belief: Prior, batch shape (...) (the filterpy backend: one belief).
            z: Measurements, shape (..., m) ([m, rad, rad] for the leader model), or
                ``None`` when nothing was measured (the belief is returned unchanged).
            follower_pose: Measuring robot's pose, broadcastable to (..., 3)
                [m, m, rad]; required by models with ``dim_aux > 0``.
            mask: Optional bool, shape broadcastable to the batch (...): False marks
                an element as not measured (its prior is kept and its row of ``z``
                may hold NaN).

        Returns:
            ``(posterior, innovation)``; the innovation is ``None`` when ``z`` is None.
            The particle filter's is that of the particle mean, the IMM's the
            μ-weighted combination of its modes'.

        Raises:
            ValueError: If ``z`` or ``follower_pose`` holds NaN or inf (in a measured
                element) or has the wrong trailing shape, or a measurement overflows
                the update (:func:`check_innovation`, naming the element).
        """
        b = self._check_update(belief, mask)
        if z is None:
            return b, None
        return self._innovate(b, z, follower_pose, mask)

    def _check_update(self, belief: BeliefT, mask: ArrayLike | None) -> BeliefT:
        """The belief to update, checked where the filter checks it."""
        return belief

    @abc.abstractmethod
    def _innovate(
        self, b: BeliefT, z: ArrayLike, follower_pose: ArrayLike | None, mask: ArrayLike | None
    ) -> tuple[BeliefT, Innovation | None]:
        """:meth:`update_with_innovation` of a checked belief with a measurement."""


def follower_aux(
    model: StateSpaceModel, follower_pose: ArrayLike | None, batch: tuple[int, ...]
) -> NDArray[np.float64]:
    """The update's auxiliary input: the checked follower pose (..., 3), or an empty
    (*batch, 0) for a model with ``dim_aux == 0``.

    Raises:
        ValueError: If the model needs ``follower_pose`` and it is None, or it holds
            NaN or inf or has the wrong trailing shape.
    """
    if not model.dim_aux:
        return np.zeros((*batch, 0))
    if follower_pose is None:
        raise ValueError("follower_pose (..., 3) is required by this model's update")
    return check_array("follower_pose", follower_pose, (model.dim_aux,))


class KalmanFilterBase(UpdateFromInnovation[Gaussian], abc.ABC):
    """Base of the Gaussian filters: ``initial_belief``, ``predict``, ``update``.

    Subclasses implement ``_predict(b) -> Gaussian`` and
    ``_update(b, z, aux) -> (Gaussian, nu, S)`` for a full batch; this class checks
    inputs, handles ``z=None`` and the per-element ``mask``, and keeps the object
    free of state (it holds configuration only).

    Args:
        model: The state-space model.
        dt: Sampling period [s].
    """

    name: str = "base"
    keeps_chol: bool = False

    def __init__(self, model: StateSpaceModel, dt: float) -> None:
        self.model = model
        self.dt = check_dt(dt)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dt={self.dt}, {self._params_repr()})"

    def _params_repr(self) -> str:
        return ""

    # -- public API ---------------------------------------------------------------
    def initial_belief(self, mean: ArrayLike, cov: ArrayLike) -> Gaussian:
        """Start a batch of beliefs.

        Args:
            mean: Initial means, shape (..., n).
            cov: Initial covariances, shape (..., n, n) or (n, n) broadcast over the
                batch; symmetric positive definite (an asymmetry within rounding,
                :data:`SYMMETRY_RTOL`, is symmetrized away).

        Returns:
            The belief (square-root filters also store the Cholesky factor, the only
            factorization of P they ever do).

        Raises:
            ValueError: If shapes disagree, or ``cov`` is not symmetric or not positive
                definite.
        """
        n = self.model.dim_x
        mean = check_array("mean", mean, (n,))
        cov, S = check_covariance(cov, n, mean.shape[:-1])
        mean = self.model.x_wrap(mean)
        return Gaussian(mean, cov.copy(), S if self.keeps_chol else None)

    def predict(self, belief: Gaussian) -> Gaussian:
        """Time update over one step ``dt``.

        Args:
            belief: Posterior at step k, mean (..., n).

        Returns:
            Prior at step k+1, same shapes; P positive definite (see :meth:`_repair`).
        """
        return self._repair(self._predict(self._check_belief(belief)))

    def _check_update(self, belief: Gaussian, mask: ArrayLike | None) -> Gaussian:
        return self._check_belief(belief)

    def _innovate(
        self, b: Gaussian, z: ArrayLike, follower_pose: ArrayLike | None, mask: ArrayLike | None
    ) -> tuple[Gaussian, Innovation]:
        mdl = self.model
        batch = b.mean.shape[:-1]
        z = np.asarray(z, dtype=float)
        m = check_mask(mask, batch)
        if mask is not None:
            z = np.where(m[..., None], z, 0.0)
        z = check_array("z", z, (mdl.dim_z,))
        aux = follower_aux(mdl, follower_pose, batch)
        if z.shape[:-1] != batch:
            z = np.broadcast_to(z, (*batch, mdl.dim_z))
        if aux.shape[:-1] != batch:
            aux = np.broadcast_to(aux, (*batch, mdl.dim_aux))
        post, nu, S = self._update_masked(b, z, aux, m)
        check_innovation(nu, S, z, m)
        return post, innovation_stats(nu, S, m.copy())

    # -- helpers ------------------------------------------------------------------
    def _check_belief(self, b: Any) -> Gaussian:
        if not isinstance(b, Gaussian):
            raise TypeError(
                f"belief must be a Gaussian from initial_belief/predict, got {type(b)!r}"
            )
        if b.mean.shape[-1] != self.model.dim_x:
            raise ValueError(
                f"belief.mean must have shape (..., {self.model.dim_x}), got {b.mean.shape}"
            )
        if self.keeps_chol and b.chol is None:
            raise ValueError(f"{self.name} needs a belief with chol; start it with initial_belief")
        return b

    def _repair(self, b: Gaussian) -> Gaussian:
        """``b`` with every covariance positive definite (after a predict).

        The full-covariance forms can lose definiteness: rounding near a singular P,
        or a negative centre weight. Where P has no Cholesky factor its eigenvalues
        are floored (:func:`estimators.linalg.floor_eigenvalues`); elsewhere it is
        returned as is. The square-root forms carry a factor and need none of this;
        ``_update`` implementations return a definite P themselves.
        """
        if self.keeps_chol:
            return b
        cov = floor_eigenvalues(b.cov)
        return b if cov is b.cov else Gaussian(b.mean, cov, b.chol)

    def _update_masked(
        self, b: Gaussian, z: NDArray, aux: NDArray, m: NDArray
    ) -> tuple[Gaussian, NDArray, NDArray]:
        """:meth:`_update` of the whole batch, then the prior kept where ``m`` is False."""
        post, nu, S = self._update(b, z, aux)
        if not m.all():
            chol = None
            if post.chol is not None and b.chol is not None:
                chol = np.where(m[..., None, None], post.chol, b.chol)
            post = Gaussian(
                np.where(m[..., None], post.mean, b.mean),
                np.where(m[..., None, None], post.cov, b.cov),
                chol,
            )
        return post, nu, S

    def _gain(self, Pxz: NDArray, Pzz: NDArray) -> NDArray:
        """``K = Pxz Pzz⁻¹`` by a batched solve, shape (..., n, m)."""
        return np.swapaxes(np.linalg.solve(Pzz, np.swapaxes(Pxz, -1, -2)), -1, -2)

    @abc.abstractmethod
    def _predict(self, b: Gaussian) -> Gaussian:
        """Time update of a checked belief."""

    @abc.abstractmethod
    def _update(self, b: Gaussian, z: NDArray, aux: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        """Update of a checked belief; returns ``(posterior, nu (..., m), S (..., m, m))``
        with a positive definite posterior covariance (see :meth:`_repair`)."""


class SigmaPointFilter(KalmanFilterBase):
    """A Kalman filter on one sigma-point set, :attr:`sigma`, drawn by :meth:`_make_set`
    when the filter is built."""

    def __init__(self, model: StateSpaceModel, dt: float) -> None:
        super().__init__(model, dt)
        self.sigma = self._make_set()

    @abc.abstractmethod
    def _make_set(self) -> SigmaSet:
        """The filter's sigma-point set for ``model.dim_x``."""


class MerweScaling:
    """The ``alpha, beta, kappa`` keywords of the scaled sigma points (App. A).

    A mixin before a filter base (``class UKF(MerweScaling, SigmaPointFilter)``): it
    keeps them as floats, then runs that base's ``__init__(model, dt)``, which may use
    them.
    """

    model: StateSpaceModel

    def __init__(
        self,
        model: StateSpaceModel,
        dt: float,
        *,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
    ) -> None:
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        super().__init__(model, dt)  # type: ignore[call-arg]  # the filter base's

    def _make_set(self) -> SigmaSet:
        return merwe_set(self.model.dim_x, self.alpha, self.beta, self.kappa)

    def _params_repr(self) -> str:
        return f"alpha={self.alpha}, beta={self.beta}, kappa={self.kappa}"


class CentralDifferenceStep:
    """The ``h`` keyword of the central-difference filters and their point set (App. A).

    A mixin before :class:`SigmaPointFilter`, as :class:`MerweScaling`.
    """

    model: StateSpaceModel

    def __init__(
        self, model: StateSpaceModel, dt: float, *, h: float = float(np.sqrt(3.0))
    ) -> None:
        self.h = float(h)
        super().__init__(model, dt)  # type: ignore[call-arg]  # the filter base's

    def _make_set(self) -> SigmaSet:
        return cdkf_set(self.model.dim_x, self.h)

    def _params_repr(self) -> str:
        return f"h={self.h}"
