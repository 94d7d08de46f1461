"""Process and measurement models of the leader state (thesis Sec. 4.2, Eqs. 4.1–4.2).

State ``X = [x, y, θ, v, ω]`` of the leader, in [m, m, rad, m/s, rad/s]: the order of
:mod:`formation_env.leader_state` (the env's and the controllers'), indexed by its names
``X, Y, THETA, V, OMEGA``. Eq. 4.1 lists the same entries as ``[v, ω, x, y, θ]``.
Measurement ``z = [d, φ, Δθ]``: range [m], bearing of the leader in the follower's
frame [rad] and relative orientation ``θ − θ_f`` [rad], taken by a follower at pose
``(x_f, y_f, θ_f)``.

Naming follows filterpy, not the thesis: ``Q`` is the *process* covariance and ``R``
the *measurement* covariance (the thesis swaps the letters in Appendix A).

Every function works over arbitrary leading batch axes: a state ``(..., 5)`` and a
follower pose broadcastable to ``(..., 3)``. As in :mod:`formation_env.kinematics`,
each equation is written once, as a scalar ``numba`` function (:func:`leader_motion`,
:func:`leader_measurement`, :func:`noise_map_into`) that the compiled SRUKF steps
(:mod:`estimators.kernels`) call directly, exposed to numpy callers as a generalized
ufunc. The filters do not call these functions directly; they see a
:class:`StateSpaceModel`, so the same filter code also runs the linear-Gaussian test
model of ``tests/estimators``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Literal

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.sigma_points import weighted_mean
from formation_env.kinematics import wrap_angle, wrap_scalar
from formation_env.leader_state import OMEGA, THETA, V, X, Y

__all__ = [
    "NOISE_PRESETS",
    "LeaderModel",
    "LeaderNoise",
    "NoiseFactor",
    "StateSpaceModel",
    "leader_measurement",
    "leader_model",
    "leader_motion",
    "leader_noise",
    "measurement_jacobian",
    "measurement_model",
    "noise_map",
    "noise_map_into",
    "process_covariance",
    "process_jacobian",
    "process_model",
]

#: Indices of angular entries in the leader state and in the measurement.
STATE_ANGLES: tuple[int, ...] = (THETA,)
MEASUREMENT_ANGLES: tuple[int, ...] = (1, 2)
_TWO_PI = 2.0 * np.pi
_TWO = np.zeros(2)  # the noise dimension of noise_map


@nb.njit(cache=True)
def leader_motion(v: float, w: float, x: float, y: float, th: float, dt: float) -> tuple:
    """Eq. 4.1 with p = 0 for one leader: ``(x', y', θ')`` (v and ω are kept)."""
    c, s = math.cos(th), math.sin(th)
    return (
        x + v * c * dt - 0.5 * v * w * s * dt**2,  # Eq. (4.1)
        y + v * s * dt + 0.5 * v * w * c * dt**2,  # Eq. (4.1)
        wrap_scalar(th + w * dt),  # Eq. (4.1)
    )


@nb.guvectorize(["void(float64[:], float64, float64[:])"], "(n),()->(n)", cache=True)
def _process_gu(x, dt, out):
    out[V], out[OMEGA] = x[V], x[OMEGA]
    out[X], out[Y], out[THETA] = leader_motion(x[V], x[OMEGA], x[X], x[Y], x[THETA], dt)


def process_model(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Noise-free leader motion over one step (Eq. 4.1 with p = 0; :func:`leader_motion`).

    ``v' = v``, ``ω' = ω``, ``x' = x + v cos θ dt − ½ v ω sin θ dt²``,
    ``y' = y + v sin θ dt + ½ v ω cos θ dt²``, ``θ' = θ + ω dt``.

    Args:
        x: Leader states [x, y, θ, v, ω], shape (..., 5), [m, m, rad, m/s, rad/s].
        dt: Sampling period [s].

    Returns:
        Predicted states, shape (..., 5), θ wrapped to (-π, π].
    """
    return np.asarray(_process_gu(np.asarray(x, dtype=float), float(dt)))


def process_jacobian(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Jacobian ``G = ∂f/∂X`` of :func:`process_model` (thesis Sec. 4.3).

    Args:
        x: Leader states [x, y, θ, v, ω], shape (..., 5).
        dt: Sampling period [s].

    Returns:
        ``G``, shape (..., 5, 5).
    """
    x = np.asarray(x, dtype=float)
    v, w, th = x[..., V], x[..., OMEGA], x[..., THETA]
    c, s = np.cos(th), np.sin(th)
    G = np.zeros((*x.shape, 5))
    G[..., V, V] = 1.0
    G[..., OMEGA, OMEGA] = 1.0
    G[..., X, V] = c * dt - 0.5 * w * s * dt**2
    G[..., X, OMEGA] = -0.5 * v * s * dt**2
    G[..., X, X] = 1.0
    G[..., X, THETA] = -v * s * dt - 0.5 * v * w * c * dt**2
    G[..., Y, V] = s * dt + 0.5 * w * c * dt**2
    G[..., Y, OMEGA] = 0.5 * v * c * dt**2
    G[..., Y, Y] = 1.0
    G[..., Y, THETA] = v * c * dt - 0.5 * v * w * s * dt**2
    G[..., THETA, OMEGA] = dt
    G[..., THETA, THETA] = 1.0
    return G


@nb.njit(cache=True)
def noise_map_into(th: float, dt: float, W: NDArray) -> None:
    """``W`` (5, 2) of :func:`noise_map` at heading ``th`` into W."""
    W[:, :] = 0.0
    W[X, 0] = 0.5 * math.cos(th) * dt**2
    W[Y, 0] = 0.5 * math.sin(th) * dt**2
    W[THETA, 1] = 0.5 * dt**2
    W[V, 0] = dt
    W[OMEGA, 1] = dt


@nb.guvectorize(
    ["void(float64[:], float64, float64[:], float64[:, :])"], "(n),(),(q)->(n,q)", cache=True
)
def _noise_map_gu(x, dt, like, W):  # like: (2,), for the noise dimension
    noise_map_into(x[THETA], dt, W)


def noise_map(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Map ``W`` of the acceleration noise ``p = [p_v, p_ω]`` into the state (Eq. 4.1).

    ``W = [[½cos θ dt²,0],[½sin θ dt²,0],[0,½dt²],[dt,0],[0,dt]]`` (rows x, y, θ, v, ω).
    Eq. 4.1 prints
    ``p_ω sin θ`` in the y-row; it is read as ``p_v sin θ``, the linear acceleration
    the x-row has as ``p_v cos θ`` (a p_ω there would mix units: rad/s² into m).

    Args:
        x: Leader states, shape (..., 5).
        dt: Sampling period [s].

    Returns:
        ``W``, shape (..., 5, 2), [s²; s²; s²; s; s].
    """
    return np.asarray(_noise_map_gu(np.asarray(x, dtype=float), float(dt), _TWO))


def process_covariance(x: ArrayLike, dt: float, accel_std: float, alpha_std: float) -> NDArray:
    """Process covariance ``Q = W Σp Wᵀ`` with ``Σp = diag(σ_a², σ_α²)`` (Eq. 4.1).

    Args:
        x: Leader states, shape (..., 5).
        dt: Sampling period [s].
        accel_std: σ of the linear acceleration noise p_v [m/s²].
        alpha_std: σ of the angular acceleration noise p_ω [rad/s²].

    Returns:
        ``Q``, shape (..., 5, 5) (rank 2).
    """
    L = noise_map(x, dt) * np.array([accel_std, alpha_std])
    return np.einsum("...ik,...jk->...ij", L, L)


@nb.njit(cache=True)
def leader_measurement(x: float, y: float, th: float, xf: float, yf: float, thf: float) -> tuple:
    """Eq. 4.2 without noise for one leader pose seen from one follower pose: ``(d, φ, Δθ)``."""
    dx, dy = x - xf, y - yf
    return (
        math.hypot(dx, dy),  # Eq. (4.2)
        wrap_scalar(math.atan2(dy, dx) - thf),  # Eq. (4.2), follower frame
        wrap_scalar(th - thf),  # Eq. (4.2)
    )


@nb.guvectorize(["void(float64[:], float64[:], float64[:])"], "(n),(m)->(m)", cache=True)
def _measurement_gu(x, pose, z):
    z[0], z[1], z[2] = leader_measurement(x[X], x[Y], x[THETA], pose[0], pose[1], pose[2])


def measurement_model(x: ArrayLike, follower_pose: ArrayLike) -> NDArray[np.float64]:
    """Range, bearing in the follower frame and relative orientation (Eq. 4.2;
    :func:`leader_measurement`).

    ``d = ‖p − p_f‖``, ``φ = atan2(y − y_f, x − x_f) − θ_f``, ``Δθ = θ − θ_f``.

    Args:
        x: Leader states [x, y, θ, v, ω], shape (..., 5).
        follower_pose: Follower poses [x_f, y_f, θ_f], broadcastable to (..., 3),
            [m, m, rad].

    Returns:
        ``z = [d, φ, Δθ]``, shape (..., 3), [m, rad, rad], angles wrapped to (-π, π].
    """
    x = np.asarray(x, dtype=float)
    fp = np.asarray(follower_pose, dtype=float)
    return np.asarray(_measurement_gu(x, fp))


def measurement_jacobian(x: ArrayLike, follower_pose: ArrayLike) -> NDArray[np.float64]:
    """Jacobian ``H = ∂h/∂X`` of :func:`measurement_model` (thesis Sec. 4.3).

    Rows ``[Δx/d,Δy/d,0,0,0]``, ``[−Δy/d²,Δx/d²,0,0,0]``, ``[0,0,1,0,0]``.

    Args:
        x: Leader states, shape (..., 5).
        follower_pose: Follower poses, broadcastable to (..., 3).

    Returns:
        ``H``, shape (..., 3, 5).
    """
    x = np.asarray(x, dtype=float)
    fp = np.asarray(follower_pose, dtype=float)
    dx = x[..., X] - fp[..., 0]
    dy = x[..., Y] - fp[..., 1]
    d2 = dx**2 + dy**2
    d = np.sqrt(d2)
    shape = np.broadcast_shapes(x.shape[:-1], fp.shape[:-1])
    H = np.zeros((*shape, 3, 5))
    H[..., 0, X] = dx / d
    H[..., 0, Y] = dy / d
    H[..., 1, X] = -dy / d2
    H[..., 1, Y] = dx / d2
    H[..., 2, THETA] = 1.0
    return H


#: Largest noise std of :class:`LeaderNoise` (squared, and with ``dt⁴``, it must stay a float).
MAX_STD = 1e5


@dataclasses.dataclass(frozen=True, kw_only=True)
class LeaderNoise:
    """Noise levels of the leader model (thesis Sec. 4.3: Eq. 4.1's p and Eq. 4.2's o).

    Every std is a finite number in (0, :data:`MAX_STD`].

    Attributes:
        accel_std: σ of the leader's linear acceleration p_v [m/s²].
        alpha_std: σ of the leader's angular acceleration p_ω [rad/s²].
        range_std: σ of the measured range [m].
        bearing_std: σ of the measured bearing [rad].
        orientation_std: σ of the measured relative orientation [rad].
    """

    accel_std: float = 0.02  # [m/s²]
    alpha_std: float = float(np.deg2rad(2.0))  # [rad/s²]
    range_std: float = 0.1  # [m]
    bearing_std: float = float(np.deg2rad(5.0))  # [rad]
    orientation_std: float = float(np.deg2rad(5.0))  # [rad]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            ok = isinstance(val, (int, float)) and not isinstance(val, bool)
            try:
                ok = ok and math.isfinite(val) and val > 0
            except OverflowError:  # an int beyond float range
                ok = False
            if not ok:
                raise ValueError(f"LeaderNoise.{f.name} must be a finite float > 0, got {val!r}")
            if val > MAX_STD:
                raise ValueError(f"LeaderNoise.{f.name} must be <= {MAX_STD:g}, got {val!r}")

    @property
    def R(self) -> NDArray[np.float64]:
        """Measurement covariance ``diag(σ_d², σ_φ², σ_Δθ²)``, shape (3, 3)."""
        return np.diag([self.range_std, self.bearing_std, self.orientation_std]) ** 2


#: ``"thesis"``: Sec. 4.3's σ 0.003 m/s², 0.1°/s²; ``"tuned"`` (default): σ 0.02 m/s²,
#: 2°/s², which tracks a manoeuvring leader far better: at the thesis's noise the
#: filters' NEES is ≈ 160 on the manoeuvring profiles (``python -m baselines.estimators``).
NOISE_PRESETS: dict[str, LeaderNoise] = {
    "thesis": LeaderNoise(accel_std=0.003, alpha_std=float(np.deg2rad(0.1))),
    "tuned": LeaderNoise(),
}


def leader_noise(noise: LeaderNoise | str) -> LeaderNoise:
    """The :class:`LeaderNoise` that ``noise`` names: itself, or a preset of
    :data:`NOISE_PRESETS` (the one place a preset name is looked up).

    Raises:
        ValueError: If ``noise`` is a string that names no preset.
        TypeError: If ``noise`` is neither a :class:`LeaderNoise` nor a string.
    """
    if isinstance(noise, LeaderNoise):
        return noise
    if not isinstance(noise, str):
        raise TypeError(f"noise must be a LeaderNoise or a preset name, got {type(noise)!r}")
    if noise not in NOISE_PRESETS:
        raise ValueError(
            f"noise must be a LeaderNoise or one of {sorted(NOISE_PRESETS)}, got {noise!r}"
        )
    return NOISE_PRESETS[noise]


@dataclasses.dataclass(frozen=True)
class NoiseFactor:
    """``L_Q(x, dt) = W(x, dt) diag(σ_a, σ_α)``, a factor of ``Q = W Σp Wᵀ`` (Eq. 4.1).

    A picklable callable (a closure would not be), shape (..., 5, 2).

    Attributes:
        accel_std: σ of p_v [m/s²].
        alpha_std: σ of p_ω [rad/s²].
    """

    accel_std: float
    alpha_std: float

    def __call__(self, x: NDArray, dt: float) -> NDArray:
        return noise_map(x, dt) * np.array([self.accel_std, self.alpha_std])  # W Σp^½


@dataclasses.dataclass(frozen=True, kw_only=True)
class StateSpaceModel:
    """A discrete-time model with additive Gaussian noise, as the filters see it.

    ``x_{k+1} = fx(x_k, dt) + L_q(x_k) w``, ``z_k = hx(x_k, aux) + L_r v``, with
    ``w, v`` standard normal, so ``Q = L_q L_qᵀ`` and ``R = L_r L_rᵀ``. All callables
    are batched over leading axes. ``aux`` is the follower pose for the leader model.

    Attributes:
        dim_x: State dimension n.
        dim_z: Measurement dimension m.
        dim_aux: Trailing size of ``aux`` (3 for a follower pose, 0 if unused).
        fx: ``(x (..., n), dt) -> (..., n)``.
        F_jac: ``(x (..., n), dt) -> (..., n, n)``.
        Q_sqrt: ``(x (..., n), dt) -> (..., n, q)``, any factor of Q.
        hx: ``(x (..., n), aux (..., dim_aux)) -> (..., m)``.
        H_jac: ``(x (..., n), aux) -> (..., m, n)``.
        R_sqrt: Factor of the measurement covariance, shape (m, m).
        x_angles: Indices of angular state entries (wrapped residuals, circular means).
        z_angles: Indices of angular measurement entries.
        residual_x_fn, residual_z_fn: Optional ``(a, b) -> a − b`` replacing the
            angle-index residuals (filterpy's ``residual_x/residual_z`` hooks), batched.
        x_mean_fn, z_mean_fn: Optional ``(points (..., k, n), weights (k,)) -> (..., n)``
            replacing the angle-aware weighted mean (filterpy's ``x_mean_fn/z_mean_fn``).
    """

    dim_x: int
    dim_z: int
    dim_aux: int
    fx: Callable[[NDArray, float], NDArray]
    F_jac: Callable[[NDArray, float], NDArray]
    Q_sqrt: Callable[[NDArray, float], NDArray]
    hx: Callable[[NDArray, NDArray], NDArray]
    H_jac: Callable[[NDArray, NDArray], NDArray]
    R_sqrt: NDArray
    x_angles: tuple[int, ...] = ()
    z_angles: tuple[int, ...] = ()
    residual_x_fn: Callable[[NDArray, NDArray], NDArray] | None = None
    residual_z_fn: Callable[[NDArray, NDArray], NDArray] | None = None
    x_mean_fn: Callable[[NDArray, NDArray], NDArray] | None = None
    z_mean_fn: Callable[[NDArray, NDArray], NDArray] | None = None

    def with_changes(self, **changes: object) -> StateSpaceModel:
        """A plain :class:`StateSpaceModel` with these fields changed (any subclass,
        e.g. :class:`LeaderModel`, is dropped with its fixed equations).

        Raises:
            TypeError: For a name that is not a field.
        """
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(StateSpaceModel)}
        unknown = sorted(set(changes) - set(fields))
        if unknown:
            raise TypeError(f"StateSpaceModel has no field(s) {unknown}; it has {sorted(fields)}")
        return StateSpaceModel(**{**fields, **changes})

    def Q(self, x: NDArray, dt: float) -> NDArray:
        """Process covariance at ``x``, shape (..., n, n)."""
        L = self.Q_sqrt(x, dt)
        return np.einsum("...ik,...jk->...ij", L, L)

    @property
    def R(self) -> NDArray:
        """Measurement covariance, shape (m, m)."""
        return self.R_sqrt @ self.R_sqrt.T

    def x_residual(self, a: NDArray, b: NDArray) -> NDArray:
        """``a − b`` with angular entries wrapped to [-π, π]; shapes broadcast (..., n)."""
        if self.residual_x_fn is not None:
            return self.residual_x_fn(a, b)
        return _wrapped_diff(a, b, self.x_angles)

    def z_residual(self, a: NDArray, b: NDArray) -> NDArray:
        """``a − b`` with angular measurement entries wrapped; shapes (..., m)."""
        if self.residual_z_fn is not None:
            return self.residual_z_fn(a, b)
        return _wrapped_diff(a, b, self.z_angles)

    def x_mean(self, Y: NDArray, W: NDArray) -> NDArray:
        """Weighted mean of state points Y (..., k, n), circular in the angles."""
        if self.x_mean_fn is not None:
            return self.x_mean_fn(Y, W)
        return weighted_mean(Y, W, self.x_angles)

    def z_mean(self, Y: NDArray, W: NDArray) -> NDArray:
        """Weighted mean of measurement points Y (..., k, m), circular in the angles."""
        if self.z_mean_fn is not None:
            return self.z_mean_fn(Y, W)
        return weighted_mean(Y, W, self.z_angles)

    def x_wrap(self, x: NDArray) -> NDArray:
        """Wrap the angular state entries of ``x`` (..., n) to (-π, π]."""
        return _wrap_idx(x, self.x_angles)


def _wrapped_diff(a: NDArray, b: NDArray, idx: tuple[int, ...]) -> NDArray:
    d = np.subtract(a, b, dtype=float)
    for i in idx:  # residuals: a − 2π·round(a/2π) is wrap_angle up to the ±π tie, and cheaper
        d[..., i] -= _TWO_PI * np.round(d[..., i] / _TWO_PI)
    return d


def _wrap_idx(a: NDArray, idx: tuple[int, ...]) -> NDArray:
    if not idx:
        return a
    a = np.array(a, dtype=float, copy=True)
    for i in idx:
        a[..., i] = wrap_angle(a[..., i])
    return a


class LeaderModel(StateSpaceModel):
    """The leader model of Eqs. 4.1–4.2: a :class:`StateSpaceModel` whose callables are
    fixed and whose only parameter is its :class:`LeaderNoise`.

    ``Q_sqrt = W diag(σ_a, σ_α)`` (Eq. 4.1), ``R_sqrt = diag(σ_d, σ_φ, σ_Δθ)`` (Eq. 4.2).
    Being this type is what lets the SRUKF take its compiled steps
    (:mod:`estimators.kernels`, built from the same scalar equations): the callables
    cannot be swapped (``dataclasses.replace(model, fx=...)`` raises ``TypeError``), so
    a model with other equations or hooks is a plain :class:`StateSpaceModel`
    (:meth:`~StateSpaceModel.with_changes`) and runs on numpy.

    Args:
        noise: The noise levels.

    Attributes:
        noise: The noise levels.
    """

    noise: LeaderNoise

    def __init__(self, noise: LeaderNoise) -> None:
        if not isinstance(noise, LeaderNoise):
            raise TypeError(f"noise must be a LeaderNoise, got {type(noise)!r}")
        super().__init__(
            dim_x=5,
            dim_z=3,
            dim_aux=3,
            fx=process_model,
            F_jac=process_jacobian,
            Q_sqrt=NoiseFactor(noise.accel_std, noise.alpha_std),
            hx=measurement_model,
            H_jac=measurement_jacobian,
            R_sqrt=np.diag([noise.range_std, noise.bearing_std, noise.orientation_std]),
            x_angles=STATE_ANGLES,
            z_angles=MEASUREMENT_ANGLES,
        )
        object.__setattr__(self, "noise", noise)

    def __reduce__(self) -> tuple:
        return (LeaderModel, (self.noise,))


def leader_model(noise: LeaderNoise | Literal["thesis", "tuned"] = "tuned") -> LeaderModel:
    """The leader model of Eqs. 4.1–4.2 (:class:`LeaderModel`).

    Args:
        noise: A :class:`LeaderNoise` or the name of a preset in :data:`NOISE_PRESETS`.

    Returns:
        The model with ``Q_sqrt = W diag(σ_a, σ_α)`` (Eq. 4.1) and
        ``R_sqrt = diag(σ_d, σ_φ, σ_Δθ)`` (Eq. 4.2).

    Raises:
        ValueError: If ``noise`` names no preset.
        TypeError: If ``noise`` is neither a :class:`LeaderNoise` nor a string.
    """
    return LeaderModel(leader_noise(noise))
