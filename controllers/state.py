"""Inputs shared by the formation-keeping controllers: the pair state.

A controller sees one leader-follower pair (or a batch of them): the leader's pose and
its velocities and accelerations (measured, communicated or estimated), the follower's
own pose and applied velocities, and the desired slot ``(d^d, β^d, θ^d)`` (the
separation-bearing parameters of Sec. 2.2.4). Every field carries the same leading batch
axes ``(...)``. The robot's limits are a :class:`formation_env.robot.RobotConfig`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MIN_SEPARATION", "PairState", "StatelessController", "check_positive", "pair_state"]

#: Floor of the separation d in the 1/d terms of the linearizing laws [m]. Their
#: decoupling matrices are singular at d = 0 (det G1 = o/d, Eq. 3.17; det G2 = ξ/d,
#: Eq. 3.21), where the pair's reference points coincide and β is undefined; the laws
#: use max(d, MIN_SEPARATION) so that the command stays finite there (the robots are
#: in contact long before, so no reachable formation state is changed).
MIN_SEPARATION = 1e-3


def check_positive(gains: object, *names: str) -> None:
    """Raise ``ValueError`` naming ``Class.field`` unless each field is finite and > 0."""
    for name in names:
        value = getattr(gains, name)
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{type(gains).__name__}.{name} must be finite and > 0, got {value!r}")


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


GainsT = TypeVar("GainsT")


class StatelessController(Generic[GainsT]):
    """A controller without episode state: its command is a pure law of state and gains.

    A subclass names its gains dataclass and its law,
    ``class StaticFL(StatelessController[StaticFLGains], gains=StaticFLGains,
    law=static_fl_command)``; the instance holds only the gains.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name: ClassVar[str]
    _default_gains: ClassVar[Callable[[], Any]]
    _law: ClassVar[Callable[[PairState, Any], tuple[NDArray, NDArray]]]

    def __init_subclass__(
        cls,
        *,
        gains: Callable[[], GainsT],
        law: Callable[[PairState, GainsT], tuple[NDArray, NDArray]],
        **kwargs: Any,
    ) -> None:
        super().__init_subclass__(**kwargs)
        cls._default_gains = gains
        cls._law = staticmethod(law)

    def __init__(self, gains: GainsT | None = None) -> None:
        self.gains: GainsT = type(self)._default_gains() if gains is None else gains

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Forget episode state (none for this controller; ``mask`` is accepted for the
        batched interface)."""

    def __call__(self, state: PairState, dt: float) -> tuple[NDArray, NDArray]:
        """Command ``(v, omega)`` [m/s, rad/s], shape (...) each; ``dt`` [s] is unused."""
        return type(self)._law(state, self.gains)
