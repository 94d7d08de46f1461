"""Controller 1: approximate-linearization trajectory tracking of the virtual follower.

Eq. (3.12), the linear feedback (3.11) on the error dynamics (3.10) linearized about
the feed-forward trajectory (Eq. 3.1–3.3)::

    v_s = v^f cos e3 + k1 e1
    ω_s = ω^f + k2 sign(v^f) e2 + k3 e3
    k1 = k3 = 2 c1 √(v^f² + ω^f²),   k2 = c2 |v^f|

Where the virtual follower is at rest (|v^f| below ``rest_speed``) the command comes
from the posture-stabilization fallback (:mod:`controllers.posture`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from controllers.feedforward import REST_SPEED, feedforward
from controllers.posture import PostureGains, posture_command
from controllers.state import PairState
from controllers.tracking import tracking_errors

__all__ = ["ApproxLinearization", "ApproxLinearizationGains", "approx_linearization_command"]


@dataclass(frozen=True, kw_only=True)
class ApproxLinearizationGains:
    """Gains of controller 1 (thesis values, Sec. 3.2.2).

    Attributes:
        c1: Damping coefficient in (0, 1) of ``k1 = k3 = 2 c1 √(v^f² + ω^f²)``.
        c2: Coefficient > 0 of ``k2 = c2 |v^f|`` [1/m].
        rest_speed: |v^f| [m/s] below which the posture fallback takes over.
        posture: Gains of the posture fallback.
    """

    c1: float = 0.9
    c2: float = 15.0  # [1/m]
    rest_speed: float = REST_SPEED  # [m/s]
    posture: PostureGains = field(default_factory=PostureGains)

    def __post_init__(self) -> None:
        if not 0.0 < self.c1 < 1.0:
            raise ValueError(f"ApproxLinearizationGains.c1 must be in (0, 1), got {self.c1!r}")
        if not self.c2 > 0.0:
            raise ValueError(f"ApproxLinearizationGains.c2 must be > 0, got {self.c2!r}")
        if not self.rest_speed > 0.0:
            raise ValueError(
                f"ApproxLinearizationGains.rest_speed must be > 0 [m/s], got {self.rest_speed!r}"
            )


def approx_linearization_command(
    state: PairState, gains: ApproxLinearizationGains
) -> tuple[NDArray, NDArray]:
    """Controller 1's command for a batch of pairs (Eq. 3.12).

    Args:
        state: The pair state, batch shape (...).
        gains: Controller gains.

    Returns:
        ``(v, omega)``, each shape (...) [m/s, rad/s], before velocity scaling.
    """
    ff = feedforward(
        state.leader_pose,
        state.leader_vel,
        state.leader_acc,
        state.slot,
        rest_speed=gains.rest_speed,
    )
    e1, e2, e3 = np.moveaxis(tracking_errors(ff.pose, state.follower_pose), -1, 0)
    v_f, w_f = ff.v, ff.omega
    k1 = k3 = 2.0 * gains.c1 * np.sqrt(v_f**2 + w_f**2)  # Sec. 3.2.2 gain choice
    k2 = gains.c2 * np.abs(v_f)
    v = v_f * np.cos(e3) + k1 * e1  # Eq. (3.12)
    omega = w_f + k2 * np.sign(v_f) * e2 + k3 * e3  # Eq. (3.12)
    v_p, w_p = posture_command(ff.pose, state.follower_pose, gains.posture)
    return np.where(ff.at_rest, v_p, v), np.where(ff.at_rest, w_p, omega)


class ApproxLinearization:
    """Controller 1, approximate linearization (Eq. 3.12). Stateless.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name = "approx_linearization"

    def __init__(self, gains: ApproxLinearizationGains | None = None) -> None:
        self.gains = ApproxLinearizationGains() if gains is None else gains

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Forget episode state (none for this controller; ``mask`` is accepted for the
        batched interface)."""

    def __call__(self, state: PairState, dt: float) -> tuple[NDArray, NDArray]:
        """Command ``(v, omega)`` [m/s, rad/s], shape (...) each; ``dt`` [s] is unused."""
        return approx_linearization_command(state, self.gains)
