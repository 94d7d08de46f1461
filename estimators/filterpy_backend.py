"""Single-filter filterpy backend under our ``initial_belief/predict/update`` shape.

``make_filter("ekf" | "ukf", backend="filterpy")`` returns one of these: one filterpy
``ExtendedKalmanFilter`` or ``UnscentedKalmanFilter`` (``MerweScaledSigmaPoints``),
unbatched (mean (n,)). The filterpy object is only a work area: every call loads the
belief into it and reads the result out, so the wrapper is as stateless as ours.
filterpy's UKF gets our angle hooks (``residual_x/residual_z/x_mean_fn/z_mean_fn``);
the state-dependent Q of Eq. 4.1 is set before each predict.
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators._base import (
    Innovation,
    MerweScaling,
    UpdateFromInnovation,
    check_array,
    check_covariance,
    check_dt,
    check_innovation,
    innovation_stats,
)
from estimators.gaussian import Gaussian
from estimators.linalg import floor_eigenvalues, symmetrize
from estimators.models import StateSpaceModel

__all__ = ["FilterpyEKF", "FilterpyUKF"]


def _require_filterpy() -> Any:
    try:
        import filterpy.kalman as fk
    except ImportError as e:  # pragma: no cover - filterpy is a core dependency
        raise ImportError("backend='filterpy' needs filterpy: pip install 'filterpy>=1.4.5'") from e
    return fk


class _FilterpyBase(UpdateFromInnovation[Gaussian], abc.ABC):
    name = "base"

    def __init__(self, model: StateSpaceModel, dt: float) -> None:
        self.model = model
        self.dt = check_dt(dt)
        self._kf = self._build()

    def initial_belief(self, mean: ArrayLike, cov: ArrayLike) -> Gaussian:
        """One belief: ``mean`` shape (n,), ``cov`` (n, n); batches are not supported.

        Raises:
            ValueError: As the numpy filters' (shapes, NaN, a covariance that is not
                symmetric positive definite), and for a batch.
        """
        n = self.model.dim_x
        mean = check_array("mean", mean, (n,))
        cov_in = check_array("cov", cov, (n, n))
        if mean.ndim != 1 or cov_in.ndim != 2:
            raise ValueError(
                f"backend='filterpy' runs one filter: mean must be ({n},) and cov ({n}, {n}), "
                f"got {mean.shape} and {cov_in.shape}; use backend='numpy' for batches"
            )
        cov, _ = check_covariance(cov_in, n, ())
        return Gaussian(self.model.x_wrap(mean), cov.copy())

    def _build(self) -> Any:
        """The filterpy filter object (a work area, rebuilt after unpickling)."""
        kf = self._make_kf(_require_filterpy())
        kf.R = self.model.R
        return kf

    @abc.abstractmethod
    def _make_kf(self, fk: Any) -> Any:
        """A new filterpy filter from the ``filterpy.kalman`` module ``fk``."""

    def _load(self, b: Gaussian) -> Any:
        """The work area holding (a copy of) belief ``b``."""
        kf = self._kf
        kf.x, kf.P = b.mean.copy(), b.cov.copy()
        return kf

    def predict(self, belief: Gaussian) -> Gaussian:
        """filterpy ``predict`` with ``Q = Q(x)`` (and for the EKF ``F = G(x)``)."""
        kf = self._load(belief)
        self._linearize(kf, belief.mean)
        kf.Q = self.model.Q(belief.mean, self.dt)
        kf.predict()
        return self._out(kf.x, kf.P)

    def _linearize(self, kf: Any, x: NDArray) -> None:
        """Set what filterpy's predict needs besides Q at the mean ``x``; the UKF: nothing."""

    def _fp_update(self, b: Gaussian, z: NDArray, fp: NDArray) -> tuple[Gaussian, NDArray, NDArray]:
        """Run the filterpy update on belief ``b``; returns ``(posterior, y, S)``."""
        kf = self._load(b)
        self._filterpy_update(kf, z, fp)
        return self._out(kf.x, kf.P), np.array(kf.y, dtype=float), np.array(kf.S, dtype=float)

    @abc.abstractmethod
    def _filterpy_update(self, kf: Any, z: NDArray, fp: NDArray) -> None:
        """filterpy's ``update`` of the loaded ``kf`` with ``z`` seen from ``fp``."""

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_kf"]  # filterpy objects hold local classes and lambdas
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kf = self._build()

    def _out(self, x: NDArray, P: NDArray) -> Gaussian:
        """Our belief from filterpy's ``x, P``; ``P`` symmetrized, and its eigenvalues
        floored where filterpy's update left it indefinite (long steps, wild
        measurements), as the numpy filters do."""
        cov = floor_eigenvalues(symmetrize(np.array(P, dtype=float)))
        return Gaussian(self.model.x_wrap(np.array(x, dtype=float).reshape(-1)), cov)

    def _check_update(self, belief: Gaussian, mask: ArrayLike | None) -> Gaussian:
        if mask is not None and np.asarray(mask).size != 1:
            raise ValueError(
                f"mask of a filterpy filter (one belief) must be one bool, got shape "
                f"{np.shape(mask)}"
            )
        return belief

    def _innovate(
        self, b: Gaussian, z: ArrayLike, follower_pose: ArrayLike | None, mask: ArrayLike | None
    ) -> tuple[Gaussian, Innovation | None]:
        """Update of one belief with ``z`` (m,) seen from ``follower_pose`` (3,)."""
        if mask is not None and not bool(np.asarray(mask)):
            return b, None
        mdl = self.model
        z = check_array("z", z, (mdl.dim_z,))
        if follower_pose is None:
            raise ValueError("follower_pose (3,) is required by this model's update")
        fp = check_array("follower_pose", follower_pose, (mdl.dim_aux,))
        post, nu, S = self._fp_update(b, z, fp)
        check_innovation(nu, S, z, np.array(True))
        return post, innovation_stats(nu, S, np.array(True))


class FilterpyEKF(_FilterpyBase):
    """filterpy ``ExtendedKalmanFilter`` with ``f`` from the model (not ``F x``)."""

    name = "ekf"

    def _make_kf(self, fk: Any) -> Any:
        fx, dt, mdl = self.model.fx, self.dt, self.model

        class _EKF(fk.ExtendedKalmanFilter):  # type: ignore[name-defined]
            def predict_x(self, u: Any = 0) -> None:
                self.x = fx(self.x, dt)  # type: ignore[has-type]

        return _EKF(dim_x=mdl.dim_x, dim_z=mdl.dim_z)

    def _linearize(self, kf: Any, x: NDArray) -> None:
        kf.F = self.model.F_jac(x, self.dt)

    def _filterpy_update(self, kf: Any, z: NDArray, fp: NDArray) -> None:
        mdl = self.model
        kf.update(z, mdl.H_jac, mdl.hx, args=(fp,), hx_args=(fp,), residual=mdl.z_residual)


class FilterpyUKF(MerweScaling, _FilterpyBase):
    """filterpy ``UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints(α, β, κ)``."""

    name = "ukf"

    def _make_kf(self, fk: Any) -> Any:
        mdl = self.model
        pts = fk.MerweScaledSigmaPoints(
            mdl.dim_x, alpha=self.alpha, beta=self.beta, kappa=self.kappa, subtract=mdl.x_residual
        )
        return fk.UnscentedKalmanFilter(
            dim_x=mdl.dim_x,
            dim_z=mdl.dim_z,
            dt=self.dt,
            hx=mdl.hx,
            fx=mdl.fx,
            points=pts,
            x_mean_fn=mdl.x_mean,
            z_mean_fn=mdl.z_mean,
            residual_x=mdl.x_residual,
            residual_z=mdl.z_residual,
        )

    def _filterpy_update(self, kf: Any, z: NDArray, fp: NDArray) -> None:
        kf.sigmas_f = kf.points_fn.sigma_points(kf.x, kf.P)  # points of this prior
        kf.update(z, follower_pose=fp)
