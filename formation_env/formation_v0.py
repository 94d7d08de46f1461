"""formation_v0: retired. Its factories raise :class:`DeprecatedEnv`; use ``formation_v1``.

v1 changed the episode semantics (see the Version History of
:class:`formation_env.env.FormationEnv`): in maps with a goal an episode ends at team
arrival instead of when the leader alone reaches the goal, ``max_cycles`` defaults per
map (1500 on ``office`` and ``obstacles``), and ``obstacles`` has a goal and the ``des``
leader. v0's semantics are not kept: results under the old name would silently differ.
Importing this module works (as PettingZoo's retired versions do); calling any of its
factories raises.
"""

from __future__ import annotations

from typing import Any, NoReturn

from pettingzoo.utils.deprecated_module import DeprecatedEnv

__all__ = ["DeprecatedEnv", "env", "parallel_env", "raw_env", "vector_env"]

MESSAGE = (
    "formation_v0 is retired, use formation_v1 (formation_env.formation_v1, "
    "pettingzoo id 'formation_env/formation-v1'): v1 ends an episode at team arrival "
    "(leader at the goal, every follower within 0.75 m of its feasible slot and seeing "
    "its leader) instead of when the leader alone reaches the goal, takes max_cycles "
    "per map when none is given (1500 on office and obstacles), and gives the obstacles "
    "map a goal and the des leader. Pass terminate_on_arrival=False to keep stepping "
    "after arrival."
)


def _retired(*args: Any, **kwargs: Any) -> NoReturn:
    raise DeprecatedEnv(MESSAGE)


env = parallel_env = raw_env = vector_env = _retired
