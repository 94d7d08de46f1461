"""Expert policies by name: the registry behind ``FormationConfig.expert``.

The env is the ground floor and ships no expert: packages above it put theirs here,
in either of two ways.

* An entry point in the group :data:`ENTRY_POINT_GROUP` of an installed distribution,
  ``name = "module:factory"``. The names are read from the installed metadata, so a
  config can be checked without importing anything; the factory's module is imported
  only when an env builds that expert. formation-env's own ``pyproject.toml`` lists the
  experts of :mod:`controllers` this way.
* :func:`register_expert` at import time. ``import controllers`` registers its experts
  so, which also serves a source tree whose installed metadata lacks the entry points.

A factory is called ``factory(env, **settings)`` with a ``FormationEnv`` or a
``FormationVectorEnv`` and returns a policy with ``reset()``,
``__call__(obs: dict) -> dict`` (one env) and ``act_batch(obs (B, A, D), done (B,))
-> (B, A, 2)`` (a vector env).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

__all__ = [
    "ENTRY_POINT_GROUP",
    "expert_names",
    "make_expert",
    "register_expert",
    "unknown_expert_message",
]

#: Entry-point group of expert factories (``pyproject.toml``:
#: ``[project.entry-points."formation_env.experts"]``).
ENTRY_POINT_GROUP = "formation_env.experts"

_REGISTERED: dict[str, Callable[..., Any]] = {}


def register_expert(name: str, factory: Callable[..., Any]) -> None:
    """Make ``FormationConfig(expert=name)`` build its expert with ``factory(env)``.

    A later registration of the same name replaces the earlier one, and an explicit
    registration takes precedence over an entry point of that name.

    Raises:
        ValueError: If ``name`` is not a non-empty string.
        TypeError: If ``factory`` is not callable.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"expert name must be a non-empty str, got {name!r}")
    if not callable(factory):
        raise TypeError(f"expert factory for {name!r} must be callable, got {factory!r}")
    _REGISTERED[name] = factory


@functools.cache
def _entry_points() -> dict[str, EntryPoint]:
    """The installed ``formation_env.experts`` entry points by name (read once)."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def expert_names() -> list[str]:
    """Every expert name known now, registered or from an entry point, sorted."""
    return sorted({*_REGISTERED, *_entry_points()})


def make_expert(name: str, env: Any, **settings: Any) -> Any:
    """Build the expert ``name`` for ``env``.

    Args:
        name: One of :func:`expert_names`.
        env: A ``FormationEnv`` or ``FormationVectorEnv``.
        **settings: Passed to the factory (e.g. controller gains).

    Raises:
        ValueError: If ``name`` is not registered.
    """
    factory = _REGISTERED.get(name)
    if factory is None:
        ep = _entry_points().get(name)
        if ep is None:
            raise ValueError(unknown_expert_message("expert name", name))
        factory = ep.load()
    return factory(env, **settings)


def unknown_expert_message(field: str, name: object, *, none_ok: bool = False) -> str:
    """The error for an unknown expert ``name`` given as ``field``, listing every known
    name (and None where ``none_ok``)."""
    names = expert_names()
    hint = (
        ""
        if names
        else " (none is registered: `import controllers`, or reinstall formation-env so "
        f"that its {ENTRY_POINT_GROUP!r} entry points are installed)"
    )
    alt = " or None" if none_ok else ""
    return f"{field} must be one of {names}{alt}{hint}, got {name!r}"
