"""formation_v1: the versioned public env (PettingZoo convention).

``parallel_env`` is the native ParallelEnv, ``raw_env`` its AEC form
(:class:`FormationAECEnv`, PettingZoo's ``parallel_to_aec`` conversion keeping the
parallel env's action contract), ``env`` the AEC form behind PettingZoo's
order-enforcing wrapper. See :class:`formation_env.env.FormationEnv` for the manual and
its Version History (v1: episodes end at team arrival; ``formation_v0`` is retired).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.env import AECEnv

from formation_env.config import FormationConfig
from formation_env.env import FormationEnv, validate_actions
from formation_env.vector import FormationVectorEnv

__all__ = ["FormationAECEnv", "env", "parallel_env", "raw_env", "vector_env"]


def _agent_action(agent: str, action: Any) -> NDArray[np.float64]:
    """One live agent's AEC action, checked as the parallel env checks it.

    Raises:
        TypeError: not real numbers.
        ValueError: None, masked entries, a shape other than (2,), or NaN/inf.
    """
    if action is None:
        raise ValueError(
            f"action of agent {agent!r} is None; a live agent takes an action of shape (2,) "
            "(None is only the final step of a terminated or truncated agent)"
        )
    if np.ma.is_masked(action):
        raise ValueError(f"action of agent {agent!r} has masked entries: {action!r}")
    arr = np.asarray(action)
    if arr.dtype.kind not in "biuf":
        raise TypeError(
            f"action of agent {agent!r} must be real numbers of shape (2,), "
            f"got {type(action).__name__} of dtype {arr.dtype}"
        )
    arr = arr.astype(np.float64)
    if arr.shape != (2,):
        raise ValueError(f"action of agent {agent!r} must have shape (2,), got shape {arr.shape}")
    validate_actions(arr[None], [agent])  # NaN/inf raise, naming the agent
    return arr


class FormationAECEnv(parallel_to_aec_wrapper):
    """The AEC form of :class:`~formation_env.env.FormationEnv`, with its action contract.

    The agents act in ``possible_agents`` order; the parallel env steps once the last
    one has acted. Each action is checked when it is given, as the parallel env checks
    it: NaN/inf, a wrong shape or None raise ``ValueError`` naming the agent,
    non-numbers ``TypeError``; a rejected action is not kept, so the same agent acts
    again and the cycle goes on. Finite values outside [-1, 1] are clipped (by the
    parallel env). Should the parallel step still reject the cycle, none of its actions
    is kept and the cycle starts again at the first agent. A terminated or truncated
    agent's final step takes None. ``step`` before ``reset()`` or after the episode's
    end raises ``RuntimeError``.

    Args:
        par_env: The parallel env to convert.
    """

    agent_selection: str

    def __init__(self, par_env: FormationEnv) -> None:
        super().__init__(par_env)
        self._started = False

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        super().reset(seed=seed, options=options)
        self._started = True

    def step(self, action: Any) -> None:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode has ended: call reset() first")
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            if action is not None:
                raise ValueError(
                    f"agent {agent!r} has terminated or been truncated: its final step "
                    f"takes None, got {action!r}"
                )
            super().step(None)
            return
        checked = _agent_action(agent, action)
        if not self._agent_selector.is_last():
            super().step(checked)
            return
        try:
            super().step(checked)
        except Exception:
            self._actions = dict.fromkeys(self.env.agents)
            self.agent_selection = self._agent_selector.reset()
            raise


class _OrderEnforcing(wrappers.OrderEnforcingWrapper):
    """PettingZoo's order enforcing, leaving ``step``'s errors to the AEC env.

    (PettingZoo's own wrapper only warns on a step after the end, and asserts before
    ``reset()``; :class:`FormationAECEnv` raises ``RuntimeError`` for both.)
    """

    def step(self, action: Any) -> None:
        self._has_updated = True
        self.env.step(action)


def parallel_env(
    config: FormationConfig | None = None, *, render_mode: str | None = None, **overrides: Any
) -> FormationEnv:
    """The native PettingZoo ParallelEnv (``**overrides`` are FormationConfig fields)."""
    return FormationEnv(config, render_mode=render_mode, **overrides)


def raw_env(
    config: FormationConfig | None = None, *, render_mode: str | None = None, **overrides: Any
) -> FormationAECEnv:
    """The AEC env converted from the ParallelEnv, without extra wrappers."""
    return FormationAECEnv(parallel_env(config, render_mode=render_mode, **overrides))


def env(
    config: FormationConfig | None = None, *, render_mode: str | None = None, **overrides: Any
) -> AECEnv:
    """The AEC env behind PettingZoo's order-enforcing wrapper."""
    return _OrderEnforcing(raw_env(config, render_mode=render_mode, **overrides))


def vector_env(
    num_envs: int = 1, config: FormationConfig | None = None, **overrides: Any
) -> FormationVectorEnv:
    """B worlds stepped together with per-world auto-reset (see FormationVectorEnv)."""
    return FormationVectorEnv(num_envs, config, **overrides)
