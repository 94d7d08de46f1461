"""Process and measurement models of the leader state (thesis Sec. 4.2, Eqs. 4.1–4.2).

State ``X = [v, ω, x, y, θ]`` of the leader (SPEC §7), in [m/s, rad/s, m, m, rad].
Measurement ``z = [d, φ, Δθ]``: range [m], bearing of the leader in the follower's
frame [rad] and relative orientation ``θ − θ_f`` [rad], taken by a follower at pose
``(x_f, y_f, θ_f)``.

Naming follows filterpy, not the thesis: ``Q`` is the *process* covariance and ``R``
the *measurement* covariance (the thesis swaps the letters in Appendix A).

Every function works over arbitrary leading batch axes: a state ``(..., 5)`` and a
follower pose broadcastable to ``(..., 3)``. The filters do not call these functions
directly; they see a :class:`StateSpaceModel`, so the same filter code also runs the
linear-Gaussian test model of ``tests/estimators``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimators.sigma_points import weighted_mean
from formation_env.kinematics import wrap_angle

__all__ = [
    "NOISE_PRESETS",
    "LeaderNoise",
    "NoiseFactor",
    "StateSpaceModel",
    "leader_model",
    "measurement_jacobian",
    "measurement_model",
    "noise_map",
    "process_covariance",
    "process_jacobian",
    "process_model",
]

#: Indices of angular entries in the leader state and in the measurement.
STATE_ANGLES: tuple[int, ...] = (4,)
MEASUREMENT_ANGLES: tuple[int, ...] = (1, 2)
_TWO_PI = 2.0 * np.pi


def process_model(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Noise-free leader motion over one step (Eq. 4.1 with p = 0).

    ``v' = v``, ``ω' = ω``, ``x' = x + v cos θ dt − ½ v ω sin θ dt²``,
    ``y' = y + v sin θ dt + ½ v ω cos θ dt²``, ``θ' = θ + ω dt``.

    Args:
        x: Leader states [v, ω, x, y, θ], shape (..., 5), [m/s, rad/s, m, m, rad].
        dt: Sampling period [s].

    Returns:
        Predicted states, shape (..., 5), θ wrapped to (-π, π].
    """
    x = np.asarray(x, dtype=float)
    v, w, px, py, th = (x[..., i] for i in range(5))
    c, s = np.cos(th), np.sin(th)
    out = np.empty_like(x)
    out[..., 0] = v
    out[..., 1] = w
    out[..., 2] = px + v * c * dt - 0.5 * v * w * s * dt**2  # Eq. (4.1)
    out[..., 3] = py + v * s * dt + 0.5 * v * w * c * dt**2  # Eq. (4.1)
    out[..., 4] = wrap_angle(th + w * dt)  # Eq. (4.1)
    return out


def process_jacobian(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Jacobian ``G = ∂f/∂X`` of :func:`process_model` (SPEC §7, thesis Sec. 4.3).

    Args:
        x: Leader states, shape (..., 5), [m/s, rad/s, m, m, rad].
        dt: Sampling period [s].

    Returns:
        ``G``, shape (..., 5, 5).
    """
    x = np.asarray(x, dtype=float)
    v, w, th = x[..., 0], x[..., 1], x[..., 4]
    c, s = np.cos(th), np.sin(th)
    G = np.zeros((*x.shape, 5))
    G[..., 0, 0] = 1.0
    G[..., 1, 1] = 1.0
    G[..., 2, 0] = c * dt - 0.5 * w * s * dt**2
    G[..., 2, 1] = -0.5 * v * s * dt**2
    G[..., 2, 2] = 1.0
    G[..., 2, 4] = -v * s * dt - 0.5 * v * w * c * dt**2
    G[..., 3, 0] = s * dt + 0.5 * w * c * dt**2
    G[..., 3, 1] = 0.5 * v * c * dt**2
    G[..., 3, 3] = 1.0
    G[..., 3, 4] = v * c * dt - 0.5 * v * w * s * dt**2
    G[..., 4, 1] = dt
    G[..., 4, 4] = 1.0
    return G


def noise_map(x: ArrayLike, dt: float) -> NDArray[np.float64]:
    """Map ``W`` of the acceleration noise ``p = [p_v, p_ω]`` into the state (Eq. 4.1).

    ``W = [[dt,0],[0,dt],[½cos θ dt²,0],[½sin θ dt²,0],[0,½dt²]]`` (the printed y-row's
    ``p_ω sin θ`` is read as ``p_v sin θ``, SPEC §7).

    Args:
        x: Leader states, shape (..., 5).
        dt: Sampling period [s].

    Returns:
        ``W``, shape (..., 5, 2), [s, s; s², s²; ...].
    """
    x = np.asarray(x, dtype=float)
    th = x[..., 4]
    W = np.zeros((*x.shape[:-1], 5, 2))
    W[..., 0, 0] = dt
    W[..., 1, 1] = dt
    W[..., 2, 0] = 0.5 * np.cos(th) * dt**2
    W[..., 3, 0] = 0.5 * np.sin(th) * dt**2
    W[..., 4, 1] = 0.5 * dt**2
    return W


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


def measurement_model(x: ArrayLike, follower_pose: ArrayLike) -> NDArray[np.float64]:
    """Range, bearing in the follower frame and relative orientation (Eq. 4.2).

    ``d = ‖p − p_f‖``, ``φ = atan2(y − y_f, x − x_f) − θ_f``, ``Δθ = θ − θ_f``.

    Args:
        x: Leader states, shape (..., 5), [m/s, rad/s, m, m, rad].
        follower_pose: Follower poses [x_f, y_f, θ_f], broadcastable to (..., 3),
            [m, m, rad].

    Returns:
        ``z = [d, φ, Δθ]``, shape (..., 3), [m, rad, rad], angles wrapped to (-π, π].
    """
    x = np.asarray(x, dtype=float)
    fp = np.asarray(follower_pose, dtype=float)
    dx = x[..., 2] - fp[..., 0]
    dy = x[..., 3] - fp[..., 1]
    shape = (*np.broadcast_shapes(x.shape[:-1], fp.shape[:-1]), 3)
    z = np.empty(shape)
    z[..., 0] = np.hypot(dx, dy)  # Eq. (4.2)
    z[..., 1] = wrap_angle(np.arctan2(dy, dx) - fp[..., 2])  # Eq. (4.2), follower frame
    z[..., 2] = wrap_angle(x[..., 4] - fp[..., 2])  # Eq. (4.2)
    return z


def measurement_jacobian(x: ArrayLike, follower_pose: ArrayLike) -> NDArray[np.float64]:
    """Jacobian ``H = ∂h/∂X`` of :func:`measurement_model` (thesis Sec. 4.3).

    Rows ``[0,0,Δx/d,Δy/d,0]``, ``[0,0,−Δy/d²,Δx/d²,0]``, ``[0,0,0,0,1]``.

    Args:
        x: Leader states, shape (..., 5).
        follower_pose: Follower poses, broadcastable to (..., 3).

    Returns:
        ``H``, shape (..., 3, 5).
    """
    x = np.asarray(x, dtype=float)
    fp = np.asarray(follower_pose, dtype=float)
    dx = x[..., 2] - fp[..., 0]
    dy = x[..., 3] - fp[..., 1]
    d2 = dx**2 + dy**2
    d = np.sqrt(d2)
    shape = np.broadcast_shapes(x.shape[:-1], fp.shape[:-1])
    H = np.zeros((*shape, 3, 5))
    H[..., 0, 2] = dx / d
    H[..., 0, 3] = dy / d
    H[..., 1, 2] = -dy / d2
    H[..., 1, 3] = dx / d2
    H[..., 2, 4] = 1.0
    return H


#: Largest noise std of :class:`LeaderNoise` (squared, and with ``dt⁴``, it must stay a float).
MAX_STD = 1e5


@dataclasses.dataclass(frozen=True, kw_only=True)
class LeaderNoise:
    """Noise levels of the leader model (SPEC §2 leader measurement, §7).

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
#: 2°/s², which tracks a manoeuvring leader far better (issue 4, "Tuning matters").
NOISE_PRESETS: dict[str, LeaderNoise] = {
    "thesis": LeaderNoise(accel_std=0.003, alpha_std=float(np.deg2rad(0.1))),
    "tuned": LeaderNoise(),
}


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


def leader_model(noise: LeaderNoise | Literal["thesis", "tuned"] = "tuned") -> StateSpaceModel:
    """The leader model of Eqs. 4.1–4.2 as a :class:`StateSpaceModel`.

    Args:
        noise: A :class:`LeaderNoise` or the name of a preset in :data:`NOISE_PRESETS`.

    Returns:
        The model with ``Q_sqrt = W diag(σ_a, σ_α)`` (Eq. 4.1) and
        ``R_sqrt = diag(σ_d, σ_φ, σ_Δθ)`` (Eq. 4.2).

    Raises:
        ValueError: If ``noise`` names no preset.
    """
    if isinstance(noise, str):
        if noise not in NOISE_PRESETS:
            raise ValueError(f"noise must be one of {sorted(NOISE_PRESETS)}, got {noise!r}")
        noise = NOISE_PRESETS[noise]
    if not isinstance(noise, LeaderNoise):
        raise TypeError(f"noise must be a LeaderNoise or a preset name, got {type(noise)!r}")
    q_sqrt = NoiseFactor(noise.accel_std, noise.alpha_std)
    return StateSpaceModel(
        dim_x=5,
        dim_z=3,
        dim_aux=3,
        fx=process_model,
        F_jac=process_jacobian,
        Q_sqrt=q_sqrt,
        hx=measurement_model,
        H_jac=measurement_jacobian,
        R_sqrt=np.diag([noise.range_std, noise.bearing_std, noise.orientation_std]),
        x_angles=STATE_ANGLES,
        z_angles=MEASUREMENT_ANGLES,
    )
