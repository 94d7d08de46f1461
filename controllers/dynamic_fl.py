"""Controller 4: dynamic feedback linearization with the dynamic extension ξ = v_s.

With ξ_s = v_s, ξ̇_s = a_s (Eq. 3.19) the pair (Eq. 3.20) differentiated once more gives
(Eq. 3.21) ``z̈ = G2 û_s + F2 û_l + L``, ``z = [d, β]``, ``û_s = [a_s, ω_s]``,
``û_l = [a_l, ω_l]``::

    G2 = [[cos γ, ξ sin γ], [−sin γ/d, ξ cos γ/d]]               det G2 = ξ/d
    F2 = [[−cos β, −ξ sin γ], [sin β/d, −ξ cos γ/d]]
    L  = [v_l β̇ sin β − ξ β̇ sin γ,
          ξ ḋ sin γ/d² + v_l β̇ cos β/d − v_l ḋ sin β/d² − ξ β̇ cos γ/d − ω̇_l]

with ḋ, β̇ from Eq. 3.15 at v_s = ξ. The linearizing feedback (Eq. 3.22–3.23)::

    û_s = G2⁻¹ (C − F2 û_l − L),   C = z̈^d + K1 (ż^d − ż) + K2 (z^d − z)

(z^d constant, so ż^d = z̈^d = 0) stabilizes the robot's *origin* on its slot. G2 is
singular at ξ = 0; as in the thesis (Sec. 3.3.2) ξ is reset to ±v_lower whenever
|ξ| < v_lower, on the side it came from.

The integrator ξ is the controller's state. Its acceleration is clipped to ±a_max, ξ
to ±v_max, and ω to ±ω_max, so the command is already inside the limits and the
curvature-preserving scaling of Sec. 3.1.1 leaves it alone. Scaling instead would
shrink v whenever ω saturates, which near ξ = 0 (where ω ∝ 1/ξ) pins ξ at v_lower with
the robot spinning in place; clipping ω keeps ξ the integral of a_s as Eq. 3.19 wants
(the thesis leaves this choice open).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.state import MIN_SEPARATION, PairState, check_positive
from formation_env.geometry import formation_geometry, pair_kinematics
from formation_env.kinematics import wrap_angle
from formation_env.robot import P3AT, RobotConfig

__all__ = [
    "DynamicFL",
    "DynamicFLGains",
    "dynamic_fl_accel",
    "dynamic_model",
    "reset_singular",
]


@dataclass(frozen=True, kw_only=True)
class DynamicFLGains:
    """Gains of controller 4 (thesis values, Sec. 3.3.2).

    Attributes:
        k1: Damping gain K1 on ż^d − ż [1/s].
        k2: Stiffness gain K2 on z^d − z [1/s²].
        v_lower: Singularity threshold of the reset |ξ| ≥ v_lower [m/s].
        limits: Robot limits used to clip a_s and ξ.
    """

    k1: float = 0.9  # [1/s]
    k2: float = 0.9  # [1/s²]
    v_lower: float = 0.01  # [m/s], the thesis's starting speed of its followers
    limits: RobotConfig = P3AT

    def __post_init__(self) -> None:
        check_positive(self, "k1", "k2", "v_lower")
        if self.v_lower >= self.limits.v_max:
            raise ValueError(
                f"DynamicFLGains.v_lower must be < limits.v_max [m/s], got {self.v_lower!r}"
            )


def start_extension(xi: NDArray | None, state: PairState) -> NDArray:
    """ξ for this call: the held one, with forgotten (NaN) or missing entries started
    from the follower's applied speed.

    Args:
        xi: Held ξ, batch shape (...), or None.
        state: The pair state; ``follower_vel[..., 0]`` is the applied speed [m/s].
    """
    batch = state.follower_pose.shape[:-1]
    speed = np.broadcast_to(state.follower_vel[..., 0], batch).astype(float)
    if xi is None or xi.shape != batch:
        return speed
    return np.where(np.isnan(xi), speed, xi)


def forget_extension(xi: NDArray | None, mask: NDArray[np.bool_] | None) -> NDArray | None:
    """ξ with the entries where ``mask`` is True forgotten (all when ``mask`` is None)."""
    if mask is None or xi is None:
        return None
    out = np.array(xi, dtype=float)
    out[np.broadcast_to(mask, out.shape)] = np.nan
    return out


def reset_singular(xi: ArrayLike, side: ArrayLike, v_lower: float) -> NDArray:
    """Thesis singularity reset: |ξ| < v_lower becomes ±v_lower on the side it came from.

    Args:
        xi: Extended state ξ, shape (...) [m/s].
        side: Previous ξ (its sign picks the side; 0 counts as forward), shape (...).
        v_lower: Threshold [m/s].

    Returns:
        ξ with ``|ξ| ≥ v_lower``, shape (...).
    """
    xi = np.asarray(xi, dtype=float)
    sgn = np.where(np.asarray(side, dtype=float) < 0.0, -1.0, 1.0)
    return np.where(np.abs(xi) < v_lower, sgn * v_lower, xi)  # Sec. 3.3.2 reset


def dynamic_model(
    d: ArrayLike,
    beta: ArrayLike,
    gamma: ArrayLike,
    xi: ArrayLike,
    v_l: ArrayLike,
    w_l: ArrayLike,
    alpha_l: ArrayLike,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The terms of ``z̈ = G2 û_s + F2 û_l + L`` (Eq. 3.21) and ż (Eq. 3.20).

    Args:
        d, beta, gamma: Pair geometry, shape (...) [m, rad, rad]; d > 0 (the terms
            divide by d and d²).
        xi: Follower speed ξ = v_s, shape (...) [m/s].
        v_l, w_l: Leader velocities, shape (...) [m/s, rad/s].
        alpha_l: Leader angular acceleration ω̇_l, shape (...) [rad/s²].

    Returns:
        ``(G2, F2, L, z_dot)`` of shapes (..., 2, 2), (..., 2, 2), (..., 2), (..., 2).
    """
    d, beta, gamma, xi, v_l, w_l, alpha_l = np.broadcast_arrays(
        *(np.asarray(a, dtype=float) for a in (d, beta, gamma, xi, v_l, w_l, alpha_l))
    )
    kin = pair_kinematics(d, beta, gamma, v_l, w_l, xi, 0.0)  # Eq. (3.20)
    d_dot, b_dot = kin[..., 0], kin[..., 1]
    cg, sg, cb, sb = np.cos(gamma), np.sin(gamma), np.cos(beta), np.sin(beta)
    G2 = np.stack(  # Eq. (3.21)
        [np.stack([cg, xi * sg], -1), np.stack([-sg / d, xi * cg / d], -1)], -2
    )
    F2 = np.stack(  # Eq. (3.21)
        [np.stack([-cb, -xi * sg], -1), np.stack([sb / d, -xi * cg / d], -1)], -2
    )
    L = np.stack(  # Eq. (3.21)
        [
            v_l * b_dot * sb - xi * b_dot * sg,
            xi * d_dot * sg / d**2
            + v_l * b_dot * cb / d
            - v_l * d_dot * sb / d**2
            - xi * b_dot * cg / d
            - alpha_l,
        ],
        -1,
    )
    return G2, F2, L, np.stack([d_dot, b_dot], -1)


def dynamic_fl_accel(
    state: PairState, xi: ArrayLike, gains: DynamicFLGains
) -> tuple[NDArray, NDArray]:
    """Controller 4's inputs ``û_s = (a_s, ω_s)`` for a batch of pairs (Eq. 3.22–3.23).

    Args:
        state: The pair state, batch shape (...).
        xi: Current extended state ξ, shape (...) [m/s]; must satisfy |ξ| ≥ v_lower
            (see :func:`reset_singular`) so that G2 is invertible.
        gains: Controller gains.

    Returns:
        ``(a_s, omega_s)``, each shape (...) [m/s², rad/s], unclipped; finite for any
        finite state (d is floored at :data:`~controllers.state.MIN_SEPARATION` in the
        1/d terms).
    """
    xi = np.asarray(xi, dtype=float)
    d, beta, _, gamma = formation_geometry(state.leader_pose, state.follower_pose)
    d = np.maximum(d, MIN_SEPARATION)  # G2 is singular at d = 0 (Eq. 3.21)
    v_l, w_l = state.leader_vel[..., 0], state.leader_vel[..., 1]
    a_l, alpha_l = state.leader_acc[..., 0], state.leader_acc[..., 1]
    _, F2, L, z_dot = dynamic_model(d, beta, gamma, xi, v_l, w_l, alpha_l)  # G2 inverted below
    e = np.stack([state.slot[..., 0] - d, wrap_angle(state.slot[..., 1] - beta)], -1)
    C = -gains.k1 * z_dot + gains.k2 * e  # Eq. (3.23), ż^d = z̈^d = 0
    u_l = np.stack(np.broadcast_arrays(a_l, w_l), -1)
    rhs = C - np.einsum("...ij,...j->...i", F2, u_l) - L  # Eq. (3.22)
    cg, sg = np.cos(gamma), np.sin(gamma)
    a_s = cg * rhs[..., 0] - d * sg * rhs[..., 1]  # G2⁻¹ rhs, det G2 = ξ/d, Eq. (3.22)
    omega_s = (sg * rhs[..., 0] + d * cg * rhs[..., 1]) / xi  # Eq. (3.22)
    return a_s, omega_s


class DynamicFL:
    """Controller 4, dynamic feedback linearization (Eq. 3.19–3.23).

    Holds the dynamic extension ξ, one value per pair of the batch. ξ starts at the
    follower's applied speed on the first call after :meth:`reset`.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name = "dynamic_fl"

    def __init__(self, gains: DynamicFLGains | None = None) -> None:
        self.gains = DynamicFLGains() if gains is None else gains
        self.xi: NDArray[np.float64] | None = None

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Forget ξ (where ``mask``, batch shape, is True); the next call restarts it
        from the follower's applied speed."""
        self.xi = forget_extension(self.xi, mask)

    def __call__(self, state: PairState, dt: float) -> tuple[NDArray, NDArray]:
        """Command ``(v, omega)`` for one control step.

        Args:
            state: The pair state, batch shape (...).
            dt: Control period [s], > 0.

        Returns:
            ``(v, omega)``, each shape (...) [m/s, rad/s], already inside the velocity
            limits: v = ξ after the step, ω clipped to ±ω_max.

        Raises:
            ValueError: If ``dt`` is not positive.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 [s], got {dt!r}")
        g, lim = self.gains, self.gains.limits
        self.xi = start_extension(self.xi, state)
        xi = reset_singular(self.xi, self.xi, g.v_lower)
        a_s, omega = dynamic_fl_accel(state, xi, g)
        a_s = np.clip(a_s, -lim.a_max, lim.a_max)
        xi_new = np.clip(xi + a_s * dt, -lim.v_max, lim.v_max)  # Eq. (3.19), ξ̇ = a_s
        xi_new = reset_singular(xi_new, xi, g.v_lower)
        self.xi = xi_new
        return xi_new.copy(), np.clip(omega, -lim.w_max, lim.w_max)
