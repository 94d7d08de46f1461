"""A Gymnasium ``Env`` view of one agent of the formation env.

For single-agent tools (Gymnasium's and SB3's ``check_env``, single-agent RL): the
learning agent is one follower; every other agent is driven by ``others``, a callable
mapping the parallel env's observation dict to an action dict (e.g. an expert policy),
or holds zero actions when ``others`` is None.

Registered with Gymnasium as ``formation_env/Follower-v1`` on ``import formation_env``;
``gymnasium.make("formation_env:formation_env/Follower-v1", **config)`` (and
``gymnasium.make_vec``) import it first. Keyword arguments are :class:`SingleAgentEnv`'s.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from formation_env.config import FormationConfig
from formation_env.env import FormationEnv

__all__ = ["SingleAgentEnv"]


class SingleAgentEnv(gymnasium.Env):
    """One agent of :class:`FormationEnv` as a ``gymnasium.Env``.

    Args:
        config: Scenario (keyword overrides apply on top).
        agent: The learning agent's name (default: ``follower_0``).
        others: Policy of every other agent, ``obs dict -> action dict``; None: zeros.
        render_mode: ``"rgb_array"``, ``"human"`` or None.
    """

    metadata = FormationEnv.metadata

    def __init__(
        self,
        config: FormationConfig | None = None,
        *,
        agent: str = "follower_0",
        others: Callable[[Mapping[str, NDArray]], Mapping[str, Any]] | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.par = FormationEnv(config, render_mode=render_mode, **overrides)
        if agent not in self.par.possible_agents:
            raise ValueError(f"agent must be one of {self.par.possible_agents}, got {agent!r}")
        self.agent = agent
        self.others = others
        self.render_mode = render_mode
        self.observation_space = self.par.observation_space(agent)
        self.action_space = self.par.action_space(agent)
        self._obs: dict[str, NDArray] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray, dict[str, Any]]:
        super().reset(seed=seed)
        self._obs, infos = self.par.reset(seed=seed, options=options)
        return self._obs[self.agent], infos[self.agent]

    def step(self, action: NDArray) -> tuple[NDArray, float, bool, bool, dict[str, Any]]:
        acts: dict[str, Any] = {a: np.zeros(2, np.float32) for a in self.par.agents}
        if self.others is not None:
            acts.update({a: v for a, v in self.others(self._obs).items() if a != self.agent})
        acts[self.agent] = action
        self._obs, rew, term, trunc, infos = self.par.step(acts)
        a = self.agent
        return self._obs[a], rew[a], term[a], trunc[a], infos[a]

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        return self.par.render()

    def close(self) -> None:
        self.par.close()
