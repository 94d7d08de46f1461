"""formation_v0: the versioned public env (PettingZoo convention).

``env`` is the AEC form (via ``parallel_to_aec``, with PettingZoo's order-enforcing and
bounds wrappers), ``parallel_env`` the native ParallelEnv, ``raw_env`` the unwrapped
AEC env. See :class:`formation_env.env.FormationEnv` for the manual.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import parallel_to_aec, wrappers
from pettingzoo.utils.env import AECEnv

from formation_env.config import FormationConfig
from formation_env.env import FormationEnv
from formation_env.vector import FormationVectorEnv

__all__ = ["env", "parallel_env", "raw_env", "vector_env"]


def parallel_env(
    config: FormationConfig | None = None, *, render_mode: str | None = None, **overrides: Any
) -> FormationEnv:
    """The native PettingZoo ParallelEnv (``**overrides`` are FormationConfig fields)."""
    return FormationEnv(config, render_mode=render_mode, **overrides)


def raw_env(
    config: FormationConfig | None = None, *, render_mode: str | None = None, **overrides: Any
) -> AECEnv:
    """The AEC env converted from the ParallelEnv, without extra wrappers."""
    return parallel_to_aec(parallel_env(config, render_mode=render_mode, **overrides))


def env(
    config: FormationConfig | None = None, *, render_mode: str | None = None, **overrides: Any
) -> AECEnv:
    """The AEC env with PettingZoo's assert-out-of-bounds and order-enforcing wrappers."""
    aec = raw_env(config, render_mode=render_mode, **overrides)
    aec = wrappers.AssertOutOfBoundsWrapper(aec)
    return wrappers.OrderEnforcingWrapper(aec)


def vector_env(
    num_envs: int = 1, config: FormationConfig | None = None, **overrides: Any
) -> FormationVectorEnv:
    """B worlds stepped together with per-world auto-reset (see FormationVectorEnv)."""
    return FormationVectorEnv(num_envs, config, **overrides)
