"""B formation worlds stepped in one numpy call, with per-world auto-reset.

This is the engine behind the SB3 bridge and the benchmarks. It is the same
:class:`~formation_env.sim.Simulator` as the single env, with B > 1.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from formation_env.config import FormationConfig
from formation_env.env import (
    SimulatorViews,
    _observation_space,
    as_action,
    make_config,
    validate_actions,
    world_frame,
)
from formation_env.sim import MAX_SEED, Simulator, check_seed

__all__ = ["FormationVectorEnv"]


def _masked(x: Any) -> bool:
    return isinstance(x, np.ma.MaskedArray) and bool(np.ma.is_masked(x))


class FormationVectorEnv(SimulatorViews):
    """B worlds of one scenario, arrays shaped ``(B, A, …)`` with A agents per world.

    ``reset(seed=s)`` seeds world b with ``s + b``, so world b equals a single env
    reset with ``seed=s + b`` (bit for bit). ``step(actions (B, A, 2))`` returns
    ``(obs (B, A, D), rewards (B, A), terminations (B, A), truncations (B, A), infos)``.
    A world whose episode ended is reset at once (its next seed from its own stream);
    the returned ``obs`` is then the new episode's first observation and
    ``infos["final_obs"][b]`` holds the last one of the ended episode
    (``infos["done"]`` marks those worlds). If such an auto-reset raises, the error
    propagates, the ended worlds stay as they ended, and ``step`` refuses to run until
    ``reset()``.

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
        self._failed = ""  # why step() needs a reset(), after a failed auto-reset
        self._renderer: Any = None
        self._expert: Any = None

    def reset(self, seed: int | None = None) -> tuple[NDArray[np.float32], dict[str, NDArray]]:
        """Reset every world; world b gets ``seed + b`` (or fresh entropy when None).

        All or nothing: if it raises, every world is as it was.

        Raises:
            ValueError: ``seed`` is not None or an int with ``0 <= seed`` and
                ``seed + num_envs - 1 < 2**128``; or a world's robots could not be placed.
        """
        base = check_seed(seed)
        if base is not None and base + self.num_envs - 1 >= MAX_SEED:
            raise ValueError(
                f"seed + num_envs - 1 must be < 2**128 (world b gets seed + b), got seed={base}"
            )
        seeds = [None if base is None else base + b for b in range(self.num_envs)]
        before = self._expert
        if self._expert is not None:  # the expert's state is restored on failure too
            self._expert = copy.deepcopy(self._expert, {id(self): self, id(self.sim): self.sim})
        try:
            with self.sim.atomic():
                self.sim.reset(seeds=seeds)
                done = np.zeros(self.num_envs, dtype=bool)
                obs, infos = self.sim.observations(), self._infos(done)
                if self.config.expert is not None:
                    self.expert.reset()
                    infos["expert_action"] = self.expert.act_batch(obs)
        except BaseException:
            self._expert = before
            raise
        self._started = True
        self._failed = ""
        return obs, infos

    def step(self, actions: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray, dict[str, Any]]:
        """Step all worlds; finished worlds reset alone.

        Raises:
            RuntimeError: called before ``reset()``, or after a failed auto-reset.
            TypeError: not an array of real numbers (naming the agent and world where
                one entry is the culprit).
            ValueError: wrong shape, a masked entry, or a non-finite action (naming the
                agent and world).
        """
        if not self._started:
            raise RuntimeError(f"{self._failed}call reset() before step()")
        arr = validate_actions(self._as_actions(actions), self.agents, worlds=True)
        res = self.sim.step(arr)
        done = res.terminated | res.truncated
        infos = self._infos(done)
        obs = res.obs
        if done.any():
            ids = np.flatnonzero(done)
            infos["final_obs"] = obs.copy()
            try:
                self.sim.reset(ids)
            except BaseException:
                self._started = False  # the ended worlds must not step on
                self._failed = f"the auto-reset of world(s) {ids[:8].tolist()} failed: "
                raise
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

    def _as_actions(self, actions: Any) -> NDArray[np.float64]:
        """The actions as a float64 array (B, A, 2); errors name the agent and world."""
        expected = (self.num_envs, self.num_agents, 2)
        if actions is None or isinstance(actions, (str, bytes, Mapping, set, frozenset)):
            raise TypeError(
                f"actions must be an array of shape {expected} (B, A, 2), "
                f"got {type(actions).__name__}"
            )
        try:
            arr = np.asarray(actions)
        except (TypeError, ValueError):  # ragged nesting
            arr = np.empty(0, dtype=object)
        real = arr.dtype.kind in "biuf"
        if real and arr.shape == expected and not _masked(actions):
            return arr.astype(np.float64)
        self._check_each(actions)  # error path: name the first bad (world, agent)
        if real:
            raise ValueError(f"actions must have shape {expected} (B, A, 2), got shape {arr.shape}")
        raise (ValueError if arr.dtype == object else TypeError)(
            f"actions must be real numbers of shape {expected} (B, A, 2), got dtype {arr.dtype}"
        )

    def _check_each(self, actions: Any) -> None:
        """Raise for the first entry of a (B, A, …) nesting that is not a valid action."""
        try:
            if len(actions) != self.num_envs:
                return
            rows = [actions[b] for b in range(self.num_envs)]
            if any(len(row) != self.num_agents for row in rows):
                return
        except TypeError:  # not a nesting of sequences
            return
        for b, row in enumerate(rows):  # error path only
            for a in range(self.num_agents):
                as_action(row[a], self.agents[a], world=b)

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
        """An RGB frame of one world (``render_mode="rgb_array"``).

        Raises:
            ValueError: ``world`` is not an int in [0, num_envs).
        """
        if (
            isinstance(world, (bool, np.bool_))
            or not isinstance(world, (int, np.integer))
            or not 0 <= world < self.num_envs
        ):
            raise ValueError(f"world must be an int in [0, {self.num_envs}), got {world!r}")
        if self.render_mode is None:
            return None
        from formation_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.sim.world.bounds, mode="rgb_array")
        return self._renderer.draw(world_frame(self.sim, world))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
