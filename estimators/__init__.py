"""Bayesian estimators of the leader state (thesis Ch. 4).

One shape for every filter::

    f = estimators.make_filter("srukf", dt=0.5)          # tuned noise by default
    b = f.initial_belief(mean, cov)                      # (..., 5), (..., 5, 5)
    b = f.predict(b)
    b = f.update(b, z, follower_pose)                    # z (..., 3) or None

State order ``[x, y, θ, v, ω]`` (:mod:`formation_env.leader_state`); measurement
``[range, bearing (follower frame), θ − θ_f]``. Filters hold configuration only (the
SPPF also its ``Generator``).

What is ours and what is filterpy's: filterpy's EKF, UKF, CKF and IMM run one filter
per object, so the batched EKF, UKF, CKF and IMM here are ours, tested equal to
filterpy's; filterpy has no CDKF, square-root filters or SPPF, so those are written
here too. ``backend="filterpy"`` selects filterpy's own EKF or UKF for one filter.

Observation wrappers (imported on first use): :class:`LeaderStateEstimator` for the
PettingZoo parallel env and :class:`VectorLeaderStateEstimator` for the vector env add
the ``leader_estimate`` and ``leader_estimate_var`` fields (see
:mod:`estimators.wrappers`).
"""

from __future__ import annotations

from typing import Any

from estimators._base import Innovation
from estimators.cdkf import CDKF
from estimators.ekf import EKF
from estimators.factory import FILTERS, initial_leader_belief, make_filter
from estimators.gaussian import Gaussian
from estimators.imm import IMM, IMMBelief
from estimators.models import (
    NOISE_PRESETS,
    LeaderNoise,
    StateSpaceModel,
    leader_model,
    leader_noise,
)
from estimators.sppf import SPPF, ParticleBelief
from estimators.srukf import SRCDKF, SRUKF
from estimators.ukf import CKF, UKF

__all__ = [
    "CDKF",
    "CKF",
    "EKF",
    "FILTERS",
    "IMM",
    "NOISE_PRESETS",
    "SPPF",
    "SRCDKF",
    "SRUKF",
    "UKF",
    "Gaussian",
    "IMMBelief",
    "Innovation",
    "LeaderNoise",
    "LeaderStateEstimator",
    "ParticleBelief",
    "StateSpaceModel",
    "VectorLeaderStateEstimator",
    "initial_leader_belief",
    "leader_model",
    "leader_noise",
    "make_filter",
]


def __getattr__(name: str) -> Any:
    # the wrappers import PettingZoo/Gymnasium: load them only when asked for
    if name in ("LeaderStateEstimator", "VectorLeaderStateEstimator"):
        from estimators import wrappers

        return getattr(wrappers, name)
    raise AttributeError(f"module 'estimators' has no attribute {name!r}")
