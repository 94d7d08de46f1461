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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controllers.state import PairState, StatelessController
from controllers.tracking import TrackingGains, track_virtual_follower

__all__ = ["ApproxLinearization", "ApproxLinearizationGains", "approx_linearization_command"]


@dataclass(frozen=True, kw_only=True)
class ApproxLinearizationGains(TrackingGains):
    """Gains of controller 1 (thesis values, Sec. 3.2.2): c1, rest_speed and posture as
    :class:`~controllers.tracking.TrackingGains`, and

    Attributes:
        c2: Coefficient > 0 of ``k2 = c2 |v^f|`` [1/m].
    """

    c2: float = 15.0  # [1/m]

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.c2 > 0.0:
            raise ValueError(f"ApproxLinearizationGains.c2 must be > 0, got {self.c2!r}")


def approx_linearization_command(
    state: PairState, gains: ApproxLinearizationGains
) -> tuple[NDArray, NDArray]:
    """Controller 1's command (Eq. 3.12) for a batch of pairs, as
    :func:`~controllers.tracking.track_virtual_follower`."""
    # k2 sign(v^f) e2 with k2 = c2 |v^f|, Eq. (3.12)
    return track_virtual_follower(
        state, gains, lambda v_f, e2, e3: gains.c2 * np.abs(v_f) * np.sign(v_f) * e2
    )


class ApproxLinearization(
    StatelessController[ApproxLinearizationGains],
    gains=ApproxLinearizationGains,
    law=approx_linearization_command,
):
    """Controller 1, approximate linearization (Eq. 3.12). Stateless.

    Args:
        gains: Controller gains; thesis defaults when omitted.
    """

    name = "approx_linearization"
