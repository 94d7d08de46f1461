"""This package's experts and scripted leaders in :mod:`formation_env.registry`.

Each name of :data:`controllers.expert.EXPERT_NAMES` has an expert factory here,
``factory(env, **gains) == expert_policy(name, env, **gains)``, and the Chapter 5 DES
leader has the leader factory :func:`des_leader` (``FormationConfig(leader="des")``, the
default leader of the ``office``, ``corridor`` and ``obstacles`` maps). The
``formation_env.experts`` and ``formation_env.leaders`` entry points of
``pyproject.toml`` name these objects, so an installed env finds them without importing
this package first; ``import controllers`` also registers them
(:func:`register_experts`, :func:`register_leaders`), which serves a source tree whose
installed metadata predates the entry points.

The navigation modules are imported only when an env builds a DES expert or leader.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

from controllers.expert import expert_policy
from formation_env.registry import register_expert, register_leader

__all__ = [
    "FACTORIES",
    "LEADER_FACTORIES",
    "des",
    "des_leader",
    "register_experts",
    "register_leaders",
]

approx_linearization = partial(expert_policy, "approx_linearization")
lyapunov = partial(expert_policy, "lyapunov")
static_fl = partial(expert_policy, "static_fl")
dynamic_fl = partial(expert_policy, "dynamic_fl")
hybrid = partial(expert_policy, "hybrid")
blended_hybrid = partial(expert_policy, "blended_hybrid")


def des(env: Any, **settings: Any) -> Any:
    """The DES-supervised followers of Chapter 5 (Sec. 5.3, 5.4.2) for ``env``: settings
    are :class:`controllers.navigation.follower.FollowerConfig` fields."""
    from controllers.navigation.follower import des_expert

    return des_expert(env, **settings)


def des_leader(context: Any) -> Any:
    """The DES leader of Chapter 5 (Voronoi/A* plan, supervised behaviours, Sec. 5.2),
    built from a :class:`formation_env.profiles.LeaderContext`: it acts on its own
    observation row."""
    from controllers.navigation.leader import make_des_leader

    return make_des_leader(context)


#: Factory of each name of :data:`controllers.expert.EXPERT_NAMES`.
FACTORIES: dict[str, Callable[..., Any]] = {
    "approx_linearization": approx_linearization,
    "lyapunov": lyapunov,
    "static_fl": static_fl,
    "dynamic_fl": dynamic_fl,
    "hybrid": hybrid,
    "blended_hybrid": blended_hybrid,
    "des": des,
}
#: Factory of each scripted leader of this package.
LEADER_FACTORIES: dict[str, Callable[..., Any]] = {"des": des_leader}


def register_experts() -> None:
    """Register every expert of this package in :mod:`formation_env.registry`."""
    for name, factory in FACTORIES.items():
        register_expert(name, factory)


def register_leaders() -> None:
    """Register every scripted leader of this package in :mod:`formation_env.registry`."""
    for name, factory in LEADER_FACTORIES.items():
        register_leader(name, factory)
