"""Controller 2: Lyapunov-based nonlinear tracking of the virtual follower (Eq. 3.14).

The control (3.13) of Samson / Kanayama type on the error dynamics (3.10)::

    v_s = v^f cos e3 + k1 e1
    ω_s = ω^f + k̄2 v^f (sin e3 / e3) e2 + k3 e3        (sin e3 / e3 → 1 at e3 = 0)
    k1 = k3 = 2 c1 √(v^f² + ω^f²)

with Lyapunov function ``V = k̄2/2 (e1² + e2²) + e3²/2``, ``V̇ = −k1 k̄2 e1² − k3 e3²``.
Where the virtual follower is at rest the posture fallback takes over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controllers.state import PairState, StatelessController
from controllers.tracking import TrackingGains, track_virtual_follower

__all__ = ["Lyapunov", "LyapunovGains", "lyapunov_command"]


@dataclass(frozen=True, kw_only=True)
class LyapunovGains(TrackingGains):
    """Gains of controller 2 (thesis values, Sec. 3.2.3): c1, rest_speed and posture as
    :class:`~controllers.tracking.TrackingGains`, and

    Attributes:
        k2_bar: Constant gain k̄2 > 0 [1/m²].
    """

    k2_bar: float = 15.0  # [1/m²]

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.k2_bar > 0.0:
            raise ValueError(f"LyapunovGains.k2_bar must be > 0, got {self.k2_bar!r}")


def lyapunov_command(state: PairState, gains: LyapunovGains) -> tuple[NDArray, NDArray]:
    """Controller 2's command (Eq. 3.14) for a batch of pairs, as
    :func:`~controllers.tracking.track_virtual_follower`."""
    # k̄2 v^f (sin e3 / e3) e2, np.sinc(e3/π) = sin(e3)/e3 and 1 at e3 = 0, Eq. (3.14)
    return track_virtual_follower(
        state, gains, lambda v_f, e2, e3: gains.k2_bar * v_f * np.sinc(e3 / np.pi) * e2
    )


class Lyapunov(StatelessController[LyapunovGains], gains=LyapunovGains, law=lyapunov_command):
    """Controller 2, Lyapunov-based nonlinear tracking (Eq. 3.14). Stateless.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name = "lyapunov"
