"""The PettingZoo ``ParallelEnv`` of leader-follower formation control.

See :class:`FormationEnv` for the user manual.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from formation_env.config import FormationConfig
from formation_env.sim import Simulator, check_seed

if TYPE_CHECKING:
    from formation_env.render import Frame

__all__ = ["FormationEnv", "as_action", "make_config", "validate_actions"]

_TRAIL = 400  # trail points kept per robot for rendering


def make_config(config: FormationConfig | None, overrides: Mapping[str, Any]) -> FormationConfig:
    """Apply keyword overrides to a config (``dataclasses.replace``: unknown keys fail).

    Raises:
        ValueError: an override is not a field of :class:`FormationConfig`.
    """
    base = FormationConfig() if config is None else config
    if not isinstance(base, FormationConfig):
        raise ValueError(f"config must be a FormationConfig or None, got {type(base).__name__}")
    unknown = sorted(set(overrides) - set(FormationConfig.field_names()))
    if unknown:
        raise ValueError(
            f"unknown config field(s) {unknown}; FormationConfig fields are "
            f"{list(FormationConfig.field_names())}"
        )
    return dataclasses.replace(base, **overrides) if overrides else base


_ACTION_FORM = "2 real numbers (v / v_max, omega / omega_max)"


def as_action(act: Any, agent: str, world: int | None = None) -> NDArray:
    """One agent's action as a real array of shape (2,) (``act`` itself when it is one).

    Raises:
        TypeError: not numbers (``None``, a str, dict or set, complex values, objects).
        ValueError: a shape other than (2,), or a masked array with masked entries.
        Both name the agent (and ``world`` when given).
    """
    if type(act) is np.ndarray and act.shape == (2,) and act.dtype.kind in "biuf":
        return act  # the common case, checked first
    who = f"agent {agent!r}" + ("" if world is None else f" in world {world}")
    if act is None or isinstance(act, (str, bytes, Mapping, set, frozenset)):
        raise TypeError(f"action of {who} must be {_ACTION_FORM}, got {type(act).__name__}")
    if isinstance(act, np.ma.MaskedArray) and np.ma.is_masked(act):
        raise ValueError(f"action of {who} is a masked array with masked entries; fill them first")
    try:
        arr = np.asarray(act)
    except (TypeError, ValueError):  # ragged nesting
        raise ValueError(f"action of {who} must have shape (2,), got {act!r:.80}") from None
    if arr.dtype.kind not in "biuf":
        raise TypeError(
            f"action of {who} must be {_ACTION_FORM}, got dtype {arr.dtype}: {act!r:.80}"
        )
    if arr.shape != (2,):
        raise ValueError(f"action of {who} must have shape (2,), got shape {arr.shape}")
    return arr


def validate_actions(actions: NDArray, names: list[str], *, worlds: bool = False) -> NDArray:
    """Check and clip a batch of normalized actions, shape (..., A, 2).

    Finite actions outside [-1, 1] are clipped; NaN or inf raise ``ValueError`` naming
    the agent (``names[a]``) and, with ``worlds`` (shape (B, A, 2)), the world of the
    first one, in a message of one line whatever the batch size.
    """
    bad = ~np.isfinite(actions)
    if bad.any():
        first = np.argwhere(bad)[0]
        a = int(first[-2])
        where = f" in world {int(first[0])}" if worlds and len(first) > 2 else ""
        n_bad = int(bad.any(axis=-1).sum())
        more = f" ({n_bad} non-finite actions in all)" if n_bad > 1 else ""
        row = actions[tuple(first[:-1])].tolist()
        raise ValueError(f"action of agent {names[a]!r}{where} is not finite: {row}{more}")
    return np.clip(actions, -1.0, 1.0)


class SimulatorViews:
    """Read-only views of the simulator shared by :class:`FormationEnv` and
    :class:`~formation_env.vector.FormationVectorEnv` (both hold it as ``sim``)."""

    sim: Simulator

    @property
    def scripted_leader(self) -> Any:
        """The scripted leader's policy object (e.g. the DES leader), or None.

        An expert of the followers may join it (the DES team channel); the leader
        itself acts on its own observation rows, never on the simulator.
        """
        return self.sim.scripted_leader

    @property
    def circles(self) -> NDArray:
        """This episode's circular obstacles of every world, shape (B, K, 3) [m] (a copy)."""
        return self.sim.circles.copy()


class FormationEnv(SimulatorViews, ParallelEnv):
    """Leader-follower formation control of Pioneer 3-AT robots (PettingZoo Parallel API).

    ## Description
    One leader and N followers, unicycles with the P3AT's limits (|v| ≤ 0.6 m/s,
    |ω| ≤ 0.75 rad/s, |a| ≤ 0.3 m/s², |α| ≤ 0.8 rad/s²), in a map of circular obstacles
    and walls. Each follower should hold its slot (d^d, β^d, θ^d) relative to its
    leader using its 16 sonars, a noisy range/bearing/orientation measurement of the
    leader (visible within 7 m unless a wall is in between) and its own noisy pose.
    The leader follows a velocity profile, a waypoint route, a callable, or learns.

    ## Agents
    ``follower_0 … follower_{N-1}``, plus ``leader_0`` first when ``leader="agent"``.
    No agent leaves before the episode ends.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: ``(v / v_max, ω / ω_max)``. Finite values outside
    [-1, 1] are clipped; the command is then scaled to keep its curvature and
    rate-limited by the acceleration limits. NaN/inf raise ``ValueError`` naming the agent;
    ``step`` takes a dict ``{agent: action}``, and anything but two real numbers per agent
    (complex, str, dict, set, None, a masked entry, another shape) raises
    ``TypeError``/``ValueError`` naming the agent.

    ## Observation Space
    One float32 ``Box`` shared by all agents (the role is a feature); fields by name in
    ``env.obs_layout`` (``obs[env.obs_layout["sonar"]]``). The index column is the
    default layout (16 sonars, D = 30; ``leader_info="communicated"`` appends
    ``leader_state``, D = 37). Bounds are the ``Box``'s, taken from the map and the
    sensors so that bound-based normalisers work; σ are the config's noise stds:

    | index | field | content | unit | low | high |
    |---|---|---|---|---|---|
    | 0–15 | ``sonar`` | sonar ranges, 7 = no echo | m | ``min_range`` 0.15 | ``max_range`` 7 |
    | 16 | ``leader_measurement`` | range to own leader; 0 if unseen | m | 0 | 7 + 6 σ_range |
    | 17 | | bearing of it in the own frame | rad | −π | π |
    | 18 | | θ_l − θ_f | rad | −π | π |
    | 19 | ``leader_visible`` | 1 if within 7 m and no wall in between | – | 0 | 1 |
    | 20, 21 | ``pose`` | own measured x, y | m | box − 6 σ_xy | box + 6 σ_xy |
    | 22 | | own measured θ | rad | −π | π |
    | 23, 24 | ``velocity`` | own applied v, ω | m/s, rad/s | −v_max, −ω_max | v_max, ω_max |
    | 25 | ``slot`` | own d^d (0 for ``leader_0``) | m | 0 | max d^d |
    | 26, 27 | | own β^d, θ^d | rad | −π | π |
    | 28 | ``goal`` | range to the map's goal (0 if none) | m | 0 | box diagonal |
    | 29 | | bearing of it in the own frame | rad | −π | π |
    | 30, 31 | ``leader_state`` | received x, y of own leader | m | box − 6 σ_pos | box + 6 σ_pos |
    | 32 | | received θ | rad | −π | π |
    | 33, 34 | | received v, ω | m/s, rad/s | −(limit + 6 σ) | limit + 6 σ |
    | 35, 36 | | received a, α | m/s², rad/s² | −(limit + 6 σ_acc) | limit + 6 σ_acc |
    | 37, 38 | ``slot_ego`` | own slot x, y in the own frame (``ego_obs``) | m | −reach | reach |
    | 39–43 | ``leader_ego`` | received leader x, y, θ in the own frame, v, ω | SI | see below | |

    The egocentric fields (``ego_obs=True``; absent by default, so older layouts are
    unchanged) re-express what the follower already observes in its own frame
    (x ahead, y to the left): ``leader_ego`` rotates the received ``leader_state`` by the
    measured own ``pose``; ``slot_ego`` is the slot relative to that leader pose, or,
    with a measured leader, relative to the measurement (``(r cos b, r sin b)``,
    heading θ_l − θ_f), zeros while the leader is not visible. Neither is a
    controller's error or feed-forward term; they exist so a learner need not learn
    rotations of world coordinates.
    They follow every other field (indices above: communicated; with a measured leader
    ``slot_ego`` is 30, 31 and ``leader_ego`` absent). Bounds: ``leader_ego`` x, y within
    ± (box diagonal + 12 σ_pos), θ within ±π, v, ω as ``leader_state``'s; ``slot_ego``
    within ± (that reach + max d^d), with a measured leader ± (``max_range`` + 6 σ_range
    + max d^d).

    "box" is :func:`position_box`: a bounded map's bounds; on the unbounded ``open`` map
    the start ± the farthest a robot can get in one episode. ``leader_0``'s
    ``leader_measurement``, ``slot`` and ``leader_state`` are zeros.

    ## Starting State
    ``reset`` places the leader at the map's ``start`` pose and each follower at its
    nominal slot (d^d, β^d from its own leader, in order) plus Gaussian offsets of
    ``spawn_xy_std`` (0.3 m) per axis and ``spawn_theta_std`` (0.2 rad) around the
    leader's heading, redrawn (up to ``spawn_max_tries``) until the robot overlaps no
    wall, circle or robot. Where the formation does not fit at the start, the leader's
    start moves along the map's route in 0.25 m steps to the first place where it does
    (:meth:`~formation_env.sim.Simulator.reset`); where it fits nowhere, ``reset``
    raises ``ValueError`` and changes nothing. Every robot starts at rest; the random
    circles of ``obstacles`` are drawn anew from the seed. A scripted leader first
    drives ``warmup_steps`` at v = 0.3 m/s, ω = 0.05 rad/s (the thesis's t_p phase,
    Sec. 3.3.3), then its profile.

    ## Rewards
    See :class:`formation_env.config.RewardConfig`: the negative weighted squared
    formation error, a collision penalty and a control-rate penalty per follower.

    ## Episode End
    All agents end together. Termination at *team arrival*, in maps with a goal: the
    leader is within ``goal_radius`` of the goal, every follower is within 0.75 m of
    its feasible slot and sees its leader (within sonar range, no wall in between);
    ``terminate_on_arrival=False`` keeps stepping after it. The leader reaching the
    goal alone (``goal_reached``) ends nothing. Termination also on any new collision
    with ``terminate_on_collision=True``. Truncation after ``max_cycles`` steps (None,
    the default: the map's ``default_max_cycles``, 1500 on ``office`` and
    ``obstacles``, 1000 elsewhere; ``config.episode_cycles`` is the value in force).
    Stepping after the end raises ``RuntimeError`` asking for ``reset()``.

    A follower's *feasible slot* is its nominal slot
    ``p_l + d^d (cos(θ_l + β^d), sin(θ_l + β^d))`` when a disc of the robot radius
    + 0.1 m there is free of walls and circles, inside the bounds, 2 r + 0.1 m from its
    leader and in the leader's room (no wall on the segment between them); otherwise
    the nearest such point on rings of 0.1 m steps around it, up to 3 m (see
    :func:`formation_env.geometry.feasible_slots`).

    ## Seeding
    ``reset(seed=s)`` fixes the episode (spawn, obstacles, noise, leader profile); an
    unseeded ``reset()`` continues that seed's stream. :attr:`np_random` is the
    generator wrappers may draw from (PettingZoo's convention), seeded by the same ``s``.

    ## Infos
    ``infos[agent]`` holds ground truth: ``pose`` (x, y, θ), ``velocity`` (v, ω),
    ``leader_state`` (x, y, θ, v, ω of its leader), ``formation_error``
    (e_d, e_β, e_θ), ``collisions`` (contact onsets this episode), ``leader_visible``,
    ``slot_position`` (its feasible slot, world frame, (2,) [m]), ``slot_error``
    (distance to it [m]), ``slot_feasible`` (False when no feasible point was found
    and ``slot_position`` is the nominal slot), ``goal_reached`` (the leader is at the
    goal) and ``team_arrived`` (team arrival, as above); ``leader_0`` gets zeros and
    True for the slot fields. With ``expert=...`` also ``expert_action``, the expert's
    action on the observation returned with it (the expert is reset with the env, and
    copies and pickles carry its state). Every step returns fresh arrays and dicts.

    ## Example
    >>> import numpy as np
    >>> import formation_env
    >>> env = formation_env.parallel_env(n_followers=3)
    >>> obs, infos = env.reset(seed=0)
    >>> env.agents
    ['follower_0', 'follower_1', 'follower_2']
    >>> env.observation_space("follower_0").shape, obs["follower_0"][env.obs_layout["sonar"]].shape
    ((30,), (16,))
    >>> obs, rewards, terms, truncs, infos = env.step({a: np.zeros(2) for a in env.agents})
    >>> sorted(infos["follower_0"])[:4]
    ['collisions', 'formation_error', 'goal_reached', 'leader_state']

    ## Arguments
    ``FormationEnv(config=None, *, render_mode=None, **overrides)``; see
    :class:`formation_env.config.FormationConfig` for every field.

    ## Version History
    * v1: episode semantics. In maps with a goal the episode terminates at team
      arrival, no longer when the leader alone reaches the goal (``goal_reached`` keeps
      meaning the leader arrived); ``terminate_on_arrival`` (default True) is new.
      ``max_cycles`` defaults to the map's ``default_max_cycles``: 1500 on ``office``
      and ``obstacles`` (v0: 1000 everywhere). The ``obstacles`` map has a goal, (4, 13),
      behind its random circles (now 16, drawn in a field between start and goal,
      clear of both) and the ``des`` leader by default (v0: no goal, 14 circles
      anywhere, ``vc_wc``). New infos ``team_arrived``, ``slot_position``,
      ``slot_error``, ``slot_feasible``. A learning leader's ``goal_bonus`` is paid
      once per episode (in v0 the episode ended on the step it was paid). The
      registry ids are ``formation_env/formation-v1`` (PettingZoo) and
      ``formation_env/Follower-v1`` (Gymnasium, the one-robot view); the v0 names
      raise ``DeprecatedEnv``. The dynamics, observations and the other rewards are
      those of v0. Later within v1: a control period's move longer than half the robot
      radius is resolved in sub-steps with a swept test, so no robot passes through a
      wall or a circle at any accepted ``dt`` (shorter moves, the default ``dt``'s
      included, are one step as before); a reset is all or nothing, and the start moves
      along the map's route when the formation does not fit (v0 raised); out-of-range
      config values, seeds, leader returns and actions raise naming them; the opt-in
      egocentric fields (``ego_obs``, off by default, appended after every other field;
      the default layout is unchanged); a follower is drawn only in sight of its leader and
      in its room, about its feasible slot when its slot lies in free space behind a
      wall or in another room (the default ``office`` team's fifth follower started
      in the room above on some seeds; the benchmark tasks' resets on their evaluation
      seeds are unchanged).
    * v0, as last released: besides the first release's dynamics and observations,
      ``office`` and ``corridor`` default to the ``des`` leader (first: ``route``);
      the observation ``Box`` takes its bounds from the map and the sensors (first:
      ±1e5 on every field), so bound-based normalisers work; :attr:`np_random` is
      seeded by ``reset(seed)``; the AEC forms check each action as the parallel env
      does (first: PettingZoo's assert-out-of-bounds wrapper).
    * v0, first release: the leader-follower env of Pioneer 3-AT robots with sonars,
      the leader measurement and the communication channel; episodes end when the
      leader reaches the goal.
    """

    metadata: dict[str, Any] = {
        "name": "formation_v1",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: FormationConfig | None = None,
        *,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.config = make_config(config, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.sim = Simulator(self.config, 1)
        n = self.sim.N
        followers = [f"follower_{k}" for k in range(n)]
        self.possible_agents = (["leader_0"] if self.sim.leader_learns else []) + followers
        self.agents: list[str] = []
        self.agent_name_mapping = {a: i for i, a in enumerate(self.possible_agents)}
        self.obs_layout: dict[str, slice] = dict(self.sim.layout)
        self._obs_space = _observation_space(self.sim)
        self._act_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.state_space = _state_space(self.sim)
        self._done = True
        self._np_random: np.random.Generator | None = None
        self._np_random_seed: int | None = None
        self._expert: Any = None
        self._renderer: Any = None
        self._trails: list[list[NDArray]] = []

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.agent_name_mapping:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray], dict[str, dict[str, Any]]]:
        """Start an episode; all or nothing: if it raises, the env is as it was before.

        Raises:
            ValueError: ``seed`` is not None or an int in [0, 2**128); or the robots could
                not be placed (see :meth:`Simulator.reset`).
        """
        seed = check_seed(seed)
        before = (self._np_random, self._np_random_seed, self._expert)
        if self._expert is not None:  # the expert's state is restored on failure too
            self._expert = copy.deepcopy(self._expert, {id(self): self, id(self.sim): self.sim})
        try:
            with self.sim.atomic():
                self.sim.reset(seeds=[seed])
                if seed is not None or self._np_random is None:
                    self._np_random, self._np_random_seed = seeding.np_random(seed)
                if self._expert is not None:
                    self._expert.reset()  # a new episode: no tracker or ξ carried over
                obs = self._obs_dict(self.sim.observations()[0])
                infos = self._infos(obs)
        except BaseException:
            self._np_random, self._np_random_seed, self._expert = before
            raise
        self.agents = list(self.possible_agents)
        self._done = False
        self._trails = [[p.copy()] for p in self.sim.pose[0, :, :2]]
        return obs, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, NDArray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict]
    ]:
        if self._done:
            raise RuntimeError("the episode has ended (or never started): call reset() first")
        if not isinstance(actions, (dict, Mapping)):  # dict first: the ABC check is slow
            raise TypeError(
                "actions must be a dict mapping each agent name to its action, "
                f"got {type(actions).__name__}"
            )
        batch = np.zeros((1, len(self.possible_agents), 2))
        for agent, act in actions.items():
            if agent not in self.agent_name_mapping:
                raise ValueError(f"unknown agent {agent!r} in actions; agents are {self.agents}")
            batch[0, self.agent_name_mapping[agent]] = as_action(act, agent)
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions missing for agents {missing}")
        batch = validate_actions(batch, self.possible_agents)
        res = self.sim.step(batch)
        obs = self._obs_dict(res.obs[0])
        rewards = {a: float(res.rewards[0, i]) for i, a in enumerate(self.possible_agents)}
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        terminations = {a: term for a in self.possible_agents}
        truncations = {a: trunc for a in self.possible_agents}
        infos = self._infos(obs)
        for trail, p in zip(self._trails, self.sim.pose[0, :, :2]):
            trail.append(p.copy())
            del trail[:-_TRAIL]
        if term or trunc:
            self._done = True
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _obs_dict(self, rows: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        return {a: rows[i].copy() for i, a in enumerate(self.possible_agents)}

    def _infos(self, obs: Mapping[str, NDArray]) -> dict[str, dict[str, Any]]:
        truth = self.sim.truth()
        goal = bool(self.sim.goal_reached[0])
        arrived = bool(self.sim.team_arrived[0])
        infos = {
            a: {
                "pose": truth["pose"][0, i],
                "velocity": truth["velocity"][0, i],
                "leader_state": truth["leader_state"][0, i],
                "formation_error": truth["formation_error"][0, i],
                "collisions": int(truth["collisions"][0, i]),
                "leader_visible": bool(truth["leader_visible"][0, i]),
                "slot_position": truth["slot_position"][0, i],
                "slot_error": float(truth["slot_error"][0, i]),
                "slot_feasible": bool(truth["slot_feasible"][0, i]),
                "goal_reached": goal,
                "team_arrived": arrived,
            }
            for i, a in enumerate(self.possible_agents)
        }
        if self.config.expert is not None:
            expert_actions = self.expert(obs)
            for a in self.possible_agents:
                if a in expert_actions:
                    infos[a]["expert_action"] = np.asarray(expert_actions[a], np.float32).copy()
        return infos

    @property
    def expert(self) -> Any:
        """The expert policy named by ``config.expert``, from
        :mod:`formation_env.registry` (built on first use, reset by every
        :meth:`reset`, and copied and pickled with the env, state included)."""
        if self._expert is None:
            if self.config.expert is None:
                raise ValueError("config.expert is None: set expert=<name> to get expert actions")
            from formation_env.registry import make_expert

            self._expert = make_expert(self.config.expert, self)
        return self._expert

    @property
    def np_random(self) -> np.random.Generator:
        """The env's own generator, for wrappers that draw per env (SuperSuit's ``frame_skip``).

        Seeded by ``reset(seed=s)`` with Gymnasium's ``seeding.np_random(s)``; an unseeded
        ``reset()`` keeps it running (OS entropy before the first seed). The simulation
        never draws from it: its noise comes from the episode seed's own streams.
        """
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._np_random, self._np_random_seed = value, -1

    @property
    def np_random_seed(self) -> int:
        """The seed of :attr:`np_random` (-1 when it was set by hand), Gymnasium's convention."""
        if self._np_random_seed is None:
            _ = self.np_random
        assert self._np_random_seed is not None
        return self._np_random_seed

    def state(self) -> NDArray[np.float32]:
        """Global state: x, y, θ, v, ω of every robot (leader first), shape (5 (N+1),)."""
        return self.sim.state()[0]

    # ------------------------------------------------------------------ render
    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called with render_mode=None; pass render_mode to the env"
            )
            return None
        from formation_env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(
                self.sim.world.bounds, mode=self.render_mode, fps=self.metadata["render_fps"]
            )
        return self._renderer.draw(world_frame(self.sim, 0, self._trails))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None  # the expert stays: a copy acts as the original would
        return state


def world_frame(sim: Simulator, b: int, trails: list[list[NDArray]] | None = None) -> Frame:
    """What the renderer draws of world ``b``: robots, map, sonar cones and hits, slots."""
    from formation_env.geometry import slot_position
    from formation_env.render import Frame

    pose = sim.pose[b]
    c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
    mount = sim.ray_xy[:: sim.config.sonar.rays_per_cone]  # one origin per cone
    heading = sim.ray_angle.reshape(sim.n_sonars, -1).mean(axis=1)
    ox = pose[:, None, 0] + c * mount[None, :, 0] - s * mount[None, :, 1]
    oy = pose[:, None, 1] + s * mount[None, :, 0] + c * mount[None, :, 1]
    ang = pose[:, 2:3] + heading[None, :]
    rng = sim.sonar[b]
    hits = np.stack([ox + rng * np.cos(ang), oy + rng * np.sin(ang)], axis=-1)
    slots = slot_position(pose[sim.leader_index], sim.slots)
    t = sim.step_count[b] * sim.config.dt
    err = sim.formation_error()[b]
    return Frame(
        poses=pose,
        leader_mask=np.arange(sim.R) == 0,
        circles=sim.circles[b],
        segments=sim.segments,
        sonar_origins=np.stack([ox, oy], axis=-1),
        sonar_hits=hits,
        hit_mask=rng < sim.config.sonar.max_range,
        slots=slots,
        trails=[np.array(tr) for tr in trails] if trails else (),
        goal=sim.world.goal,
        text=f"t = {t:6.1f} s   mean |e_d| = {np.abs(err[:, 0]).mean():.3f} m   "
        f"collisions = {int(sim.collisions[b].sum())}",
    )


#: Noise in the spaces' bounds is taken up to this many standard deviations: a Gaussian
#: draw beyond it has probability 2e-9.
NOISE_SIGMAS = 6.0


def position_box(sim: Simulator) -> tuple[float, float, float, float]:
    """The box ``(xmin, xmax, ymin, ymax)`` [m] the robots' true positions stay in.

    A bounded map's own bounds (its outer walls; a robot's centre stays a radius
    inside). An unbounded map (``open``): the leader's start ± the farthest a robot can
    get in one episode, the formation's extent at the spawn (Σ d^d plus 6 spawn σ per
    follower) plus ``(v_max + 6 σ_v) · episode_cycles · dt`` of driving plus a robot
    diameter per robot for pushes.
    """
    bounds = sim.world.bounds
    if bounds is not None:
        return bounds
    cfg = sim.config
    n_sig = NOISE_SIGMAS
    spawn = float(np.sum(sim.slots[:, 0])) + sim.N * n_sig * cfg.spawn_xy_std
    drive = (cfg.robot.v_max + n_sig * cfg.motion.v_std) * cfg.episode_cycles * cfg.dt
    reach = spawn + drive + 2.0 * cfg.robot.radius * sim.R
    x0, y0 = float(sim.world.start[0]), float(sim.world.start[1])
    return (x0 - reach, x0 + reach, y0 - reach, y0 + reach)


def _observation_space(sim: Simulator) -> gymnasium.spaces.Box:
    """The shared observation Box, its bounds taken from the map, the sensors and the noise.

    Every bound is finite and every field's ``high > low`` (bound-based normalisers
    divide by ``high - low``). Positions: :func:`position_box` widened by
    ``NOISE_SIGMAS`` pose σ (measured pose) or channel σ (``leader_state``); the goal
    range up to that box's diagonal; the leader range up to the sonar's ``max_range``
    (the visibility range) plus 6 range σ; received velocities and accelerations up to
    the robot's limits plus 6 channel σ.
    """
    D = sim.obs_dim
    low = np.zeros(D, dtype=np.float32)
    high = np.zeros(D, dtype=np.float32)
    cfg, pi, n_sig = sim.config, np.pi, NOISE_SIGMAS
    rob, son, sen, com = cfg.robot, cfg.sonar, cfg.sensor, cfg.comm
    xmin, xmax, ymin, ymax = position_box(sim)
    m = n_sig * sen.pose_xy_std
    diagonal = float(np.hypot(xmax - xmin + 2 * m, ymax - ymin + 2 * m))

    def put(field: str, lo: list[float], hi: list[float]) -> None:
        low[sim.layout[field]], high[sim.layout[field]] = lo, hi

    put("sonar", [son.min_range], [son.max_range])
    put("leader_measurement", [0.0, -pi, -pi], [son.max_range + n_sig * sen.range_std, pi, pi])
    put("leader_visible", [0.0], [1.0])
    put("pose", [xmin - m, ymin - m, -pi], [xmax + m, ymax + m, pi])
    put("velocity", [-rob.v_max, -rob.w_max], [rob.v_max, rob.w_max])
    put("slot", [0.0, -pi, -pi], [float(np.max(sim.slots[:, 0])), pi, pi])
    put("goal", [0.0, -pi], [diagonal, pi])
    if "leader_state" in sim.layout:  # a follower's received copy of its leader's state
        c = n_sig * com.pos_std  # the leader agent's row holds zeros
        v = rob.v_max + n_sig * com.v_std
        w = rob.w_max + n_sig * com.w_std
        a = rob.a_max + n_sig * com.acc_std
        alpha = rob.alpha_max + n_sig * com.acc_std
        lo = [min(xmin - c, 0.0), min(ymin - c, 0.0), -pi, -v, -w, -a, -alpha]
        hi = [max(xmax + c, 0.0), max(ymax + c, 0.0), pi, v, w, a, alpha]
        put("leader_state", lo, hi)
    d_max = float(np.max(sim.slots[:, 0]))
    if "leader_ego" in sim.layout:  # relative position: at most the box's diagonal
        v = rob.v_max + n_sig * com.v_std
        w = rob.w_max + n_sig * com.w_std
        reach = diagonal + 2 * n_sig * com.pos_std
        put("leader_ego", [-reach, -reach, -pi, -v, -w], [reach, reach, pi, v, w])
        put("slot_ego", [-reach - d_max] * 2, [reach + d_max] * 2)
    elif "slot_ego" in sim.layout:  # from the measurement: range up to max_range + 6 σ
        reach = son.max_range + n_sig * sen.range_std + d_max
        put("slot_ego", [-reach] * 2, [reach] * 2)
    return gymnasium.spaces.Box(low, high, (D,), np.float32)


def _state_space(sim: Simulator) -> gymnasium.spaces.Box:
    """Box of :meth:`Simulator.state`: x, y, θ, v, ω per robot (positions: :func:`position_box`)."""
    rob = sim.config.robot
    xmin, xmax, ymin, ymax = position_box(sim)
    lo = np.tile([xmin, ymin, -np.pi, -rob.v_max, -rob.w_max], sim.R).astype(np.float32)
    hi = np.tile([xmax, ymax, np.pi, rob.v_max, rob.w_max], sim.R).astype(np.float32)
    return gymnasium.spaces.Box(lo, hi, (5 * sim.R,), np.float32)
