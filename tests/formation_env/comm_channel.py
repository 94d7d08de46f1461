"""Shared check of the communication channel: the leader state an agent is sent is the
true one of ``delay`` steps before."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import formation_env
from formation_env import CommConfig


def delayed_channel_env(delay: int, **config: Any) -> Any:
    """A parallel env whose followers are sent their leader's state ``delay`` steps late
    (no motion noise), reset with seed 0."""
    env = formation_env.parallel_env(
        leader_info="communicated", motion_noise=False, comm=CommConfig(delay=delay), **config
    )
    env.reset(seed=0)
    return env


def assert_sent_states_are_delayed(
    env: Any, delay: int, steps: int, actions: Callable[[Sequence[str]], dict[str, Any]]
) -> None:
    """Step ``env`` ``steps`` times with ``actions(env.agents)``; from step ``delay + 1`` on,
    every agent's observed leader state equals the true one (``infos``) ``delay`` steps
    before."""
    L = env.obs_layout["leader_state"]
    truth = []
    for _ in range(steps):
        obs, _, _, _, infos = env.step(actions(env.agents))
        truth.append({a: infos[a]["leader_state"] for a in env.agents})
        if len(truth) > delay:
            for a in env.agents:
                np.testing.assert_allclose(obs[a][L][:5], truth[-1 - delay][a], atol=1e-5)
