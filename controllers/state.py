"""Inputs shared by the formation-keeping controllers: the pair state and the robot limits.

A controller sees one leader-follower pair (or a batch of them): the leader's pose and
its velocities and accelerations (measured, communicated or estimated), the follower's
own pose and applied velocities, and the desired slot ``(d^d, β^d, θ^d)`` (SPEC §3).
Every field carries the same leading batch axes ``(...)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MIN_SEPARATION", "P3AT_LIMITS", "PairState", "RobotLimits", "pair_state"]

#: Floor of the separation d in the 1/d terms of the linearizing laws [m]. Their
#: decoupling matrices are singular at d = 0 (det G1 = o/d, Eq. 3.17; det G2 = ξ/d,
#: Eq. 3.21), where the pair's reference points coincide and β is undefined; the laws
#: use max(d, MIN_SEPARATION) so that the command stays finite there (the robots are
#: in contact long before, so no reachable formation state is changed).
MIN_SEPARATION = 1e-3


@dataclass(frozen=True, kw_only=True)
class RobotLimits:
    """Velocity and acceleration limits of a unicycle robot (Sec. 3.1.1).

    Attributes:
        v_max: Linear velocity limit [m/s].
        w_max: Angular velocity limit [rad/s].
        a_max: Linear acceleration limit [m/s²].
        alpha_max: Angular acceleration limit [rad/s²].
    """

    v_max: float = 0.6  # [m/s]
    w_max: float = 0.75  # [rad/s]
    a_max: float = 0.3  # [m/s²]
    alpha_max: float = 0.8  # [rad/s²]

    def __post_init__(self) -> None:
        for name in ("v_max", "w_max", "a_max", "alpha_max"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"RobotLimits.{name} must be finite and > 0, got {value!r}")


#: The Pioneer 3-AT's limits (Sec. 3.1.1).
P3AT_LIMITS = RobotLimits()


class PairState(NamedTuple):
    """What a formation controller knows about one leader-follower pair.

    Attributes:
        leader_pose: Leader pose [x, y, theta], shape (..., 3), [m, m, rad].
        leader_vel: Leader velocities [v, omega], shape (..., 2), [m/s, rad/s].
        leader_acc: Leader accelerations [a, alpha], shape (..., 2), [m/s², rad/s²].
        follower_pose: Follower pose [x, y, theta], shape (..., 3).
        follower_vel: Follower applied velocities [v, omega], shape (..., 2).
        slot: Desired formation values [d^d, beta^d, theta^d], shape (..., 3), [m, rad, rad].
    """

    leader_pose: NDArray[np.float64]
    leader_vel: NDArray[np.float64]
    leader_acc: NDArray[np.float64]
    follower_pose: NDArray[np.float64]
    follower_vel: NDArray[np.float64]
    slot: NDArray[np.float64]


def pair_state(
    leader_pose: ArrayLike,
    leader_vel: ArrayLike,
    follower_pose: ArrayLike,
    slot: ArrayLike,
    *,
    leader_acc: ArrayLike | None = None,
    follower_vel: ArrayLike | None = None,
) -> PairState:
    """Build a :class:`PairState`, broadcasting every field to common batch axes.

    Args:
        leader_pose: Shape (..., 3) [m, m, rad].
        leader_vel: Shape (..., 2) [m/s, rad/s].
        follower_pose: Shape (..., 3).
        slot: Shape (..., 3) [m, rad, rad].
        leader_acc: Shape (..., 2) [m/s², rad/s²]; zeros when omitted.
        follower_vel: Shape (..., 2); zeros when omitted.

    Returns:
        The pair state, float64 arrays with one shared batch shape.

    Raises:
        ValueError: If a field has the wrong last-axis length or the batch axes do not
            broadcast.
    """
    fields = {
        "leader_pose": (leader_pose, 3),
        "leader_vel": (leader_vel, 2),
        "leader_acc": (np.zeros(2) if leader_acc is None else leader_acc, 2),
        "follower_pose": (follower_pose, 3),
        "follower_vel": (np.zeros(2) if follower_vel is None else follower_vel, 2),
        "slot": (slot, 3),
    }
    arrays = {}
    for name, (value, width) in fields.items():
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != width:
            raise ValueError(f"{name} must have shape (..., {width}), got {arr.shape}")
        arrays[name] = arr
    try:
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrays.values()))
    except ValueError as exc:
        shapes = {k: a.shape for k, a in arrays.items()}
        raise ValueError(f"pair state fields do not broadcast: {shapes}") from exc
    return PairState(
        **{k: np.broadcast_to(a, batch + a.shape[-1:]).copy() for k, a in arrays.items()}
    )
