"""Controller 2: Lyapunov-based nonlinear tracking of the virtual follower (Eq. 3.14).

The control (3.13) of Samson / Kanayama type on the error dynamics (3.10)::

    v_s = v^f cos e3 + k1 e1
    ω_s = ω^f + k̄2 v^f (sin e3 / e3) e2 + k3 e3        (sin e3 / e3 → 1 at e3 = 0)
    k1 = k3 = 2 c1 √(v^f² + ω^f²)

with Lyapunov function ``V = k̄2/2 (e1² + e2²) + e3²/2``, ``V̇ = −k1 k̄2 e1² − k3 e3²``.
Where the virtual follower is at rest the posture fallback takes over.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from controllers.feedforward import REST_SPEED, feedforward
from controllers.posture import PostureGains, posture_command
from controllers.state import PairState
from controllers.tracking import tracking_errors

__all__ = ["Lyapunov", "LyapunovGains", "lyapunov_command"]


@dataclass(frozen=True, kw_only=True)
class LyapunovGains:
    """Gains of controller 2 (thesis values, Sec. 3.2.3).

    Attributes:
        c1: Damping coefficient in (0, 1) of ``k1 = k3 = 2 c1 √(v^f² + ω^f²)``.
        k2_bar: Constant gain k̄2 > 0 [1/m²].
        rest_speed: |v^f| [m/s] below which the posture fallback takes over.
        posture: Gains of the posture fallback.
    """

    c1: float = 0.9
    k2_bar: float = 15.0  # [1/m²]
    rest_speed: float = REST_SPEED  # [m/s]
    posture: PostureGains = field(default_factory=PostureGains)

    def __post_init__(self) -> None:
        if not 0.0 < self.c1 < 1.0:
            raise ValueError(f"LyapunovGains.c1 must be in (0, 1), got {self.c1!r}")
        if not self.k2_bar > 0.0:
            raise ValueError(f"LyapunovGains.k2_bar must be > 0, got {self.k2_bar!r}")
        if not self.rest_speed > 0.0:
            raise ValueError(f"LyapunovGains.rest_speed must be > 0 [m/s], got {self.rest_speed!r}")


def lyapunov_command(state: PairState, gains: LyapunovGains) -> tuple[NDArray, NDArray]:
    """Controller 2's command for a batch of pairs (Eq. 3.14).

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
    k1 = k3 = 2.0 * gains.c1 * np.sqrt(v_f**2 + w_f**2)  # Sec. 3.2.3 gain choice
    sinc_e3 = np.sinc(e3 / np.pi)  # sin(e3)/e3, 1 at e3 = 0
    v = v_f * np.cos(e3) + k1 * e1  # Eq. (3.14)
    omega = w_f + gains.k2_bar * v_f * sinc_e3 * e2 + k3 * e3  # Eq. (3.14)
    v_p, w_p = posture_command(ff.pose, state.follower_pose, gains.posture)
    return np.where(ff.at_rest, v_p, v), np.where(ff.at_rest, w_p, omega)


class Lyapunov:
    """Controller 2, Lyapunov-based nonlinear tracking (Eq. 3.14). Stateless.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name = "lyapunov"

    def __init__(self, gains: LyapunovGains | None = None) -> None:
        self.gains = LyapunovGains() if gains is None else gains

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Forget episode state (none for this controller; ``mask`` is accepted for the
        batched interface)."""

    def __call__(self, state: PairState, dt: float) -> tuple[NDArray, NDArray]:
        """Command ``(v, omega)`` [m/s, rad/s], shape (...) each; ``dt`` [s] is unused."""
        return lyapunov_command(state, self.gains)
