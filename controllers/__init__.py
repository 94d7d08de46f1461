"""Expert controllers of the thesis: formation keeping (Ch. 3) and the DES supervisor (Ch. 5).

Formation-keeping controllers (each a small class with a frozen gains dataclass,
``reset()`` and ``__call__(state, dt) -> (v, omega)``, batched over leading axes):

========================  ======================================  ==============
name                      class                                   thesis
========================  ======================================  ==============
``approx_linearization``  :class:`ApproxLinearization`            Eq. 3.12
``lyapunov``              :class:`Lyapunov`                       Eq. 3.14
``static_fl``             :class:`StaticFL`                       Eq. 3.16–3.18
``dynamic_fl``            :class:`DynamicFL`                      Eq. 3.19–3.23
``hybrid``                :class:`ThesisHybrid`                   Ch. 4 intro
``blended_hybrid``        :class:`BlendedHybrid`                  this project
========================  ======================================  ==============

:func:`expert_policy` (``name`` one of :data:`EXPERT_NAMES`: these and ``"des"``, the
Chapter 5 DES-supervised followers) drives env agents from their observations.
Importing this package registers every expert name and the ``"des"`` leader in
:mod:`formation_env.registry`, so ``FormationConfig(expert=name)`` and
``FormationConfig(leader="des")`` accept them (:mod:`controllers.factories`).
"""

from __future__ import annotations

from controllers.approx_linearization import ApproxLinearization, ApproxLinearizationGains
from controllers.dynamic_fl import DynamicFL, DynamicFLGains
from controllers.expert import EXPERT_NAMES, EXPERTS, ExpertPolicy, LeaderTracker, expert_policy
from controllers.factories import register_experts, register_leaders
from controllers.feedforward import (
    FeedForward,
    achievable_heading,
    achievable_orientation_error,
    feedforward,
)
from controllers.hybrid import BlendedHybrid, BlendedHybridGains, ThesisHybrid, ThesisHybridGains
from controllers.lyapunov import Lyapunov, LyapunovGains
from controllers.posture import PostureGains, posture_command
from controllers.state import PairState, pair_state
from controllers.static_fl import StaticFL, StaticFLGains
from controllers.tracking import tracking_errors

register_experts()  # FormationConfig(expert=name) accepts them from now on
register_leaders()  # and FormationConfig(leader="des")

#: Controller classes by name.
CONTROLLERS = {
    "approx_linearization": ApproxLinearization,
    "lyapunov": Lyapunov,
    "static_fl": StaticFL,
    "dynamic_fl": DynamicFL,
    "hybrid": ThesisHybrid,
    "blended_hybrid": BlendedHybrid,
}

__all__ = [
    "CONTROLLERS",
    "EXPERTS",
    "EXPERT_NAMES",
    "ApproxLinearization",
    "ApproxLinearizationGains",
    "BlendedHybrid",
    "BlendedHybridGains",
    "DynamicFL",
    "DynamicFLGains",
    "ExpertPolicy",
    "FeedForward",
    "LeaderTracker",
    "Lyapunov",
    "LyapunovGains",
    "PairState",
    "PostureGains",
    "StaticFL",
    "StaticFLGains",
    "ThesisHybrid",
    "ThesisHybridGains",
    "achievable_heading",
    "achievable_orientation_error",
    "expert_policy",
    "feedforward",
    "pair_state",
    "posture_command",
    "tracking_errors",
]
