"""This package's experts in :mod:`formation_env.registry`.

Each name of :data:`controllers.expert.EXPERT_NAMES` has a factory here,
``factory(env, **gains) == expert_policy(name, env, **gains)``. The
``formation_env.experts`` entry points of ``pyproject.toml`` name these objects, so an
installed env finds them without importing this package first; ``import controllers``
also registers them (:func:`register_experts`), which serves a source tree whose
installed metadata predates the entry points.
"""

from __future__ import annotations

from functools import partial

from controllers.expert import expert_policy
from formation_env.registry import register_expert

__all__ = ["FACTORIES", "register_experts"]

approx_linearization = partial(expert_policy, "approx_linearization")
lyapunov = partial(expert_policy, "lyapunov")
static_fl = partial(expert_policy, "static_fl")
dynamic_fl = partial(expert_policy, "dynamic_fl")
hybrid = partial(expert_policy, "hybrid")
blended_hybrid = partial(expert_policy, "blended_hybrid")
des = partial(expert_policy, "des")

#: Factory of each name of :data:`controllers.expert.EXPERT_NAMES`.
FACTORIES = {
    "approx_linearization": approx_linearization,
    "lyapunov": lyapunov,
    "static_fl": static_fl,
    "dynamic_fl": dynamic_fl,
    "hybrid": hybrid,
    "blended_hybrid": blended_hybrid,
    "des": des,
}


def register_experts() -> None:
    """Register every expert of this package in :mod:`formation_env.registry`."""
    for name, factory in FACTORIES.items():
        register_expert(name, factory)
