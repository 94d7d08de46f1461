"""B formation worlds stepped in one numpy call, with per-world auto-reset.

This is the engine behind the SB3 bridge and the benchmarks. It is the same
:class:`~formation_env.sim.Simulator` as the single env, with B > 1.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from formation_env.config import FormationConfig
from formation_env.env import _observation_space, frame_arrays, make_config, validate_actions
from formation_env.sim import Simulator

__all__ = ["FormationVectorEnv"]


class FormationVectorEnv:
    """B worlds of one scenario, arrays shaped ``(B, A, …)`` with A agents per world.

    ``reset(seed=s)`` seeds world b with ``s + b``, so world b equals a single env
    reset with ``seed=s + b`` (bit for bit). ``step(actions (B, A, 2))`` returns
    ``(obs (B, A, D), rewards (B, A), terminations (B, A), truncations (B, A), infos)``.
    A world whose episode ended is reset at once (its next seed from its own stream);
    the returned ``obs`` is then the new episode's first observation and
    ``infos["final_obs"][b]`` holds the last one of the ended episode
    (``infos["done"]`` marks those worlds).

    ``infos`` is a dict of arrays with leading shape (B, A): ``pose``, ``velocity``,
    ``leader_state``, ``formation_error``, ``collisions``, ``leader_visible``,
    ``slot_position`` (B, A, 2), ``slot_error``, ``slot_feasible``;
    ``robot_collisions`` (B, R), every robot's, the scripted leader's included; and (B,):
    ``goal_reached``, ``team_arrived``, ``done``, ``step``. They describe the step's end
    state, before a finished world is reset. Episode ends and infos are those of
    :class:`~formation_env.env.FormationEnv`. With ``expert=NAME``,
    ``infos["expert_action"]`` (B, A, 2) holds the expert's action on the returned
    ``obs`` (zeros for agents it does not drive, ``leader_0``); the expert is reset with
    every world that resets.

    Args:
        num_envs: B.
        config: Base config; keyword overrides apply on top (unknown keys raise).
    """

    metadata: dict[str, Any] = {
        "name": "formation_v1",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: FormationConfig | None = None,
        *,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.config = make_config(config, overrides)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.sim = Simulator(self.config, num_envs)
        self.num_envs = num_envs
        n = self.sim.N
        self.agents = (["leader_0"] if self.sim.leader_learns else []) + [
            f"follower_{k}" for k in range(n)
        ]
        self.num_agents = len(self.agents)
        self.obs_layout: dict[str, slice] = dict(self.sim.layout)
        self.single_observation_space = _observation_space(self.sim)
        self.single_action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._started = False
        self._renderer: Any = None
        self._expert: Any = None

    def reset(self, seed: int | None = None) -> tuple[NDArray[np.float32], dict[str, NDArray]]:
        """Reset every world; world b gets ``seed + b`` (or fresh entropy when None)."""
        seeds = [None if seed is None else seed + b for b in range(self.num_envs)]
        self.sim.reset(seeds=seeds)
        self._started = True
        done = np.zeros(self.num_envs, dtype=bool)
        obs, infos = self.sim.observations(), self._infos(done)
        if self.config.expert is not None:
            self.expert.reset()
            infos["expert_action"] = self.expert.act_batch(obs)
        return obs, infos

    def step(self, actions: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray, dict[str, Any]]:
        """Step all worlds; finished worlds reset alone.

        Raises:
            RuntimeError: called before ``reset()``.
            ValueError: wrong shape, or a non-finite action (naming the agent and world).
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        arr = np.asarray(actions, dtype=np.float64)
        expected = (self.num_envs, self.num_agents, 2)
        if arr.shape != expected:
            raise ValueError(f"actions must have shape {expected} (B, A, 2), got {arr.shape}")
        arr = validate_actions(arr, self.agents)
        res = self.sim.step(arr)
        done = res.terminated | res.truncated
        infos = self._infos(done)
        obs = res.obs
        if done.any():
            ids = np.flatnonzero(done)
            infos["final_obs"] = obs.copy()
            self.sim.reset(ids)
            obs = obs.copy()
            obs[ids] = self.sim.observations()[ids]
        if self.config.expert is not None:  # on the returned obs; reset worlds restart it
            infos["expert_action"] = self.expert.act_batch(obs, done)
        A = self.num_agents
        term = np.repeat(res.terminated[:, None], A, axis=1)
        trunc = np.repeat(res.truncated[:, None], A, axis=1)
        return obs, res.rewards, term, trunc, infos

    @property
    def expert(self) -> Any:
        """The batched expert named by ``config.expert``, from
        :mod:`formation_env.registry` (built on first use)."""
        if self._expert is None:
            if self.config.expert is None:
                raise ValueError("config.expert is None: set expert=<name> to get expert actions")
            from formation_env.registry import make_expert

            self._expert = make_expert(self.config.expert, self)
        return self._expert

    def _infos(self, done: NDArray) -> dict[str, Any]:
        infos: dict[str, Any] = self.sim.truth()
        infos["robot_collisions"] = self.sim.collisions.copy()  # (B, R), leader first
        infos["goal_reached"] = self.sim.goal_reached.copy()
        infos["team_arrived"] = self.sim.team_arrived.copy()
        infos["done"] = done
        infos["step"] = self.sim.step_count.copy()
        return infos

    def state(self) -> NDArray[np.float32]:
        """Global state of every world, shape (B, 5 R)."""
        return self.sim.state()

    def render(self, world: int = 0) -> NDArray[np.uint8] | None:
        """An RGB frame of one world (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        from formation_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.sim.world.bounds, mode="rgb_array")
        return self._renderer.draw(**frame_arrays(self.sim, world))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
