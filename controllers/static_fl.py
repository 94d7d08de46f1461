"""Controller 3: static feedback linearization, the l-ψ controller of Desai et al.

The output is an offset point ahead of the follower's origin (Eq. 3.16, o_y = 0)::

    p_s^n = p_s + o (cos θ_s, sin θ_s)

and d, β, γ are computed from p_s^n. Its pair kinematics (Eq. 3.17) are
``ż = G1 u_s + F1 u_l`` with ``z = [d, β]``, ``u = [v, ω]``::

    G1 = [[cos γ, o sin γ], [−sin γ / d, o cos γ / d]]      det G1 = o / d
    F1 = [[−cos β, 0], [sin β / d, −1]]

and the linearizing feedback (Eq. 3.18) ``u_s = G1⁻¹ (K (z^d − z) − F1 u_l)`` makes
``ż = K (z^d − z)``. It converges the *offset point*, so the robot's origin settles o
away from its slot (the thesis's criticism, Sec. 1.2.3).

``origin_on_slot=True`` (not in the thesis; used by :class:`controllers.hybrid.BlendedHybrid`)
moves the target of the offset point by o along the feed-forward line of motion θ^f
(Eq. 3.3), so that in steady formation motion the origin, not the offset point, lands
on the slot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.feedforward import feedforward
from controllers.state import MIN_SEPARATION, PairState, StatelessController, check_positive
from formation_env.geometry import formation_geometry
from formation_env.kinematics import wrap_angle

__all__ = ["StaticFL", "StaticFLGains", "offset_point", "static_fl_command", "static_fl_target"]


@dataclass(frozen=True, kw_only=True)
class StaticFLGains:
    """Gains of controller 3 (thesis values, Sec. 3.3.1).

    Attributes:
        k1: Gain on the distance error [1/s].
        k2: Gain on the bearing error [1/s].
        offset: Offset o of the output point along the heading [m].
        origin_on_slot: Shift the target so the origin (not the offset point) lands on
            the slot in steady motion (not in the thesis; default off).
    """

    k1: float = 0.9  # [1/s]
    k2: float = 0.9  # [1/s]
    offset: float = 0.3  # [m]
    origin_on_slot: bool = False

    def __post_init__(self) -> None:
        check_positive(self, "k1", "k2", "offset")


def offset_point(pose: ArrayLike, offset: float) -> NDArray:
    """The output point ``p + o (cos θ, sin θ)`` with the robot's heading (Eq. 3.16).

    Args:
        pose: Robot poses [x, y, theta], shape (..., 3), [m, m, rad].
        offset: Offset o along the heading [m].

    Returns:
        Poses of the output point [x^n, y^n, theta], shape (..., 3).
    """
    p = np.asarray(pose, dtype=float)
    out = p.copy()
    out[..., 0] = p[..., 0] + offset * np.cos(p[..., 2])  # Eq. (3.16)
    out[..., 1] = p[..., 1] + offset * np.sin(p[..., 2])  # Eq. (3.16)
    return out


def static_fl_target(state: PairState, gains: StaticFLGains) -> NDArray:
    """Desired output ``z^d = [d^d, β^d]`` of the offset point, shape (..., 2).

    The slot's (d^d, β^d) unless ``gains.origin_on_slot``; then the (d, β) of the point
    o from the slot along the feed-forward line of motion θ^f (Eq. 3.3), in the direction
    on that line nearer the follower's heading (so that Eq. 3.3's kπ flip at a reversal
    does not move the target).
    """
    slot = state.slot
    if not gains.origin_on_slot:
        return slot[..., :2]
    ff = feedforward(state.leader_pose, state.leader_vel, state.leader_acc, slot)
    heading = ff.pose[..., 2]
    # the line of motion θ^f mod π is continuous through a reversal (Eq. 3.3's kπ flips);
    # take the direction on it nearer the follower's heading
    behind = np.cos(heading - state.follower_pose[..., 2]) < 0.0
    target = ff.pose.copy()
    target[..., 2] = np.where(behind, heading + np.pi, heading)
    target = offset_point(target, gains.offset)
    d_t, beta_t, _, _ = formation_geometry(state.leader_pose, target)
    return np.stack([d_t, beta_t], axis=-1)


def static_fl_command(state: PairState, gains: StaticFLGains) -> tuple[NDArray, NDArray]:
    """Controller 3's command for a batch of pairs (Eq. 3.18).

    Args:
        state: The pair state, batch shape (...).
        gains: Controller gains.

    Returns:
        ``(v, omega)``, each shape (...) [m/s, rad/s], before velocity scaling; finite
        for any finite state (d is floored at
        :data:`~controllers.state.MIN_SEPARATION` in the 1/d terms).
    """
    o = gains.offset
    z_d = static_fl_target(state, gains)
    d, beta, _, gamma = formation_geometry(state.leader_pose, offset_point(state.follower_pose, o))
    d = np.maximum(d, MIN_SEPARATION)  # G1 is singular at d = 0 (Eq. 3.17)
    v_l, w_l = state.leader_vel[..., 0], state.leader_vel[..., 1]
    r1 = gains.k1 * (z_d[..., 0] - d) + np.cos(beta) * v_l  # K(z^d − z) − F1 u_l, Eq. (3.18)
    r2 = gains.k2 * wrap_angle(z_d[..., 1] - beta) - np.sin(beta) / d * v_l + w_l
    cg, sg = np.cos(gamma), np.sin(gamma)
    v = cg * r1 - d * sg * r2  # G1⁻¹ r, det G1 = o/d, Eq. (3.18)
    omega = (sg * r1 + d * cg * r2) / o  # Eq. (3.18)
    return v, omega


class StaticFL(StatelessController[StaticFLGains], gains=StaticFLGains, law=static_fl_command):
    """Controller 3, static feedback linearization with an offset point (Eq. 3.16–3.18).

    Stateless.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name = "static_fl"
