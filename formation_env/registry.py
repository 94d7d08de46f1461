"""Experts and scripted leaders by name: the registries behind ``FormationConfig.expert``
and ``FormationConfig.leader``.

The env is the ground floor and ships no expert and no planning leader: packages above
it put theirs here, in either of two ways.

* An entry point of an installed distribution, ``name = "module:factory"``, in the group
  :data:`EXPERT_GROUP` (experts) or :data:`LEADER_GROUP` (leaders). The names are read
  from the installed metadata, so a config can be checked without importing anything;
  the factory's module is imported only when an env builds that expert or leader.
  formation-env's own ``pyproject.toml`` lists the experts and the ``"des"`` leader of
  :mod:`controllers` this way.
* :func:`register_expert` / :func:`register_leader` at import time. ``import
  controllers`` registers its own so, which also serves a source tree whose installed
  metadata lacks the entry points.

An expert factory is called ``factory(env, **settings)`` with a ``FormationEnv`` or a
``FormationVectorEnv`` and returns a policy with ``reset()``,
``__call__(obs: dict) -> dict`` (one env) and ``act_batch(obs (B, A, D), done (B,))
-> (B, A, 2)`` (a vector env).

A leader factory is called ``factory(context)`` with a
:class:`~formation_env.profiles.LeaderContext` (the scenario, B and the observation
layout; never the simulator) and returns a batched policy ``(state (B, 5), t (B,)) ->
(v, ω)``, optionally with ``reset(ids)``; a policy with ``observes = True`` is called
with the leader's own observation rows ``(B, D)`` instead of the true state. The names of the
built-in profiles (:data:`formation_env.profiles.PROFILES`) and ``"agent"`` are taken.

>>> from formation_env import registry
>>> "des" in registry.leader_names() and "des" in registry.expert_names()  # controllers'
True
>>> registry.make_leader("nobody", None)
Traceback (most recent call last):
    ...
ValueError: leader name must be one of [...], got 'nobody'
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from formation_env.profiles import PROFILES

__all__ = [
    "ENTRY_POINT_GROUP",
    "EXPERTS",
    "EXPERT_GROUP",
    "LEADERS",
    "LEADER_GROUP",
    "Registry",
    "expert_names",
    "leader_names",
    "make_expert",
    "make_leader",
    "register_expert",
    "register_leader",
    "unknown_expert_message",
]

#: Entry-point group of expert factories (``pyproject.toml``:
#: ``[project.entry-points."formation_env.experts"]``).
EXPERT_GROUP = "formation_env.experts"
#: The same, under its first name.
ENTRY_POINT_GROUP = EXPERT_GROUP
#: Entry-point group of scripted-leader factories
#: (``[project.entry-points."formation_env.leaders"]``).
LEADER_GROUP = "formation_env.leaders"


@functools.cache
def _entry_points(group: str) -> dict[str, EntryPoint]:
    """The installed entry points of ``group`` by name (read once per group)."""
    return {ep.name: ep for ep in entry_points(group=group)}


class Registry:
    """Factories by name: explicit registrations over one entry-point group.

    Args:
        kind: What the factories make, for messages (``"expert"``, ``"leader"``).
        group: The entry-point group.
        reserved: Names that cannot be registered (built in elsewhere).

    Attributes:
        factories: The explicit registrations, name → factory.
    """

    def __init__(self, kind: str, group: str, reserved: Iterable[str] = ()) -> None:
        self.kind, self.group = kind, group
        self.reserved = tuple(reserved)
        self.factories: dict[str, Callable[..., Any]] = {}

    def register(self, name: str, factory: Callable[..., Any]) -> None:
        """Make ``name`` build with ``factory``.

        A later registration of the same name replaces the earlier one, and an explicit
        registration takes precedence over an entry point of that name.

        Raises:
            ValueError: If ``name`` is not a non-empty string, or is reserved.
            TypeError: If ``factory`` is not callable.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty str, got {name!r}")
        if name in self.reserved:
            raise ValueError(
                f"{self.kind} name {name!r} is built in ({list(self.reserved)}); choose another"
            )
        if not callable(factory):
            raise TypeError(f"{self.kind} factory for {name!r} must be callable, got {factory!r}")
        self.factories[name] = factory

    def names(self) -> list[str]:
        """Every name known now, registered or from an entry point, sorted."""
        return sorted({*self.factories, *_entry_points(self.group)} - set(self.reserved))

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.names()

    def load(self, name: str) -> Callable[..., Any]:
        """The factory of ``name`` (its module imported now, for an entry point).

        Raises:
            ValueError: If ``name`` is not known, listing every known name.
        """
        factory = self.factories.get(name)
        if factory is None:
            ep = _entry_points(self.group).get(name) if name not in self.reserved else None
            if ep is None:
                raise ValueError(self.unknown_message(f"{self.kind} name", name))
            factory = ep.load()
        return factory

    def make(self, name: str, *args: Any, **settings: Any) -> Any:
        """``factory(*args, **settings)`` of the factory of ``name``.

        Raises:
            ValueError: If ``name`` is not known, listing every known name.
        """
        return self.load(name)(*args, **settings)

    def unknown_message(
        self, field: str, name: object, *, before: Iterable[str] = (), after: str = ""
    ) -> str:
        """The error for an unknown ``name`` given as ``field``: every accepted name (the
        ``before`` names, then this registry's), then ``after`` (e.g. " or a callable")."""
        names = [*before, *self.names()]
        hint = (
            ""
            if self.names()
            else f" (no {self.kind} is registered: `import controllers`, or reinstall "
            f"formation-env so that its {self.group!r} entry points are installed)"
        )
        return f"{field} must be one of {names}{after}{hint}, got {name!r}"


#: Expert factories ``factory(env, **settings)``.
EXPERTS = Registry("expert", EXPERT_GROUP)
#: Scripted-leader factories ``factory(context)``.
LEADERS = Registry("leader", LEADER_GROUP, reserved=(*PROFILES, "agent"))


def register_expert(name: str, factory: Callable[..., Any]) -> None:
    """Make ``FormationConfig(expert=name)`` build its expert with ``factory(env)``.

    Raises:
        ValueError: If ``name`` is not a non-empty string.
        TypeError: If ``factory`` is not callable.
    """
    EXPERTS.register(name, factory)


def expert_names() -> list[str]:
    """Every expert name known now, registered or from an entry point, sorted."""
    return EXPERTS.names()


def make_expert(name: str, env: Any, **settings: Any) -> Any:
    """Build the expert ``name`` for ``env``.

    Args:
        name: One of :func:`expert_names`.
        env: A ``FormationEnv`` or ``FormationVectorEnv``.
        **settings: Passed to the factory (e.g. controller gains).

    Raises:
        ValueError: If ``name`` is not registered.
    """
    return EXPERTS.make(name, env, **settings)


def unknown_expert_message(field: str, name: object, *, none_ok: bool = False) -> str:
    """The error for an unknown expert ``name`` given as ``field``, listing every known
    name (and None where ``none_ok``)."""
    return EXPERTS.unknown_message(field, name, after=" or None" if none_ok else "")


def register_leader(name: str, factory: Callable[..., Any]) -> None:
    """Make ``FormationConfig(leader=name)`` build its leader with ``factory(context)``.

    Raises:
        ValueError: If ``name`` is empty, a built-in profile or ``"agent"``.
        TypeError: If ``factory`` is not callable.
    """
    LEADERS.register(name, factory)


def leader_names() -> tuple[str, ...]:
    """Every leader name ``FormationConfig.leader`` accepts besides callables: the
    profiles, the registered leaders, ``"agent"``."""
    return (*PROFILES, *LEADERS.names(), "agent")


def make_leader(name: str, context: Any) -> Any:
    """Build the registered leader ``name`` from a :class:`~formation_env.profiles.LeaderContext`.

    Raises:
        ValueError: If ``name`` is not a registered leader, listing every known name.
    """
    return LEADERS.make(name, context)
