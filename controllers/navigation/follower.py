"""The DES follower expert ``expert_policy("des", env)`` (thesis Sec. 5.3, 5.4.2).

Every follower of every world runs the supervised ``O ∥ F`` automaton (Table 5.2) in
one batched call (:meth:`DESFollowerExpert.act_batch`), on events from its own sonars
and leader measurement (:mod:`controllers.navigation.perception`):

=============================  =========================================================
state (behaviour)              law
=============================  =========================================================
O1F2 formation keeping         the hybrid formation controller (Ch. 3–4), as ``"hybrid"``
O3F2 obstacle avoidance +      Eq. 5.5–5.6: hold d13 = d* to the leader and
formation                      d23 = r + clearance to the obstacle (u2: a team mate's
                               broadcast velocity: inter-robot collision avoidance)
O2F2 wall following +          Eq. 5.7–5.8: hold d13 = d*, d23 = d_wall, β23 = ∓π/2
formation                      to a virtual robot sliding on the wall at speed v2
O2F1 wall following            the leader's wall following (Sec. 5.2.2), alone
O3F1 reactive avoidance        turn away from the nearest echo, creep forward
O1F1 leader lost               go to where the leader was last seen, then stop
=============================  =========================================================

The slot ``(d*, β*)`` a follower holds is its reference from the DES leader's team
channel (:mod:`controllers.navigation.formation`: its feasible slot, or a place in the
queue along the leader's trail through a door), or its nominal slot when the leader is
not a DES leader. The events fire only when they matter for that reference: β1 when an
obstacle within ``obstacle_range`` lies on the way to the reference point, β2 when a
wall alongside is nearer the reference than ``d_wall``, β3 once that has been over for
``release_after``.

"Leader lost" (γ1) fires when the leader has been unseen for ``lost_after``: out of
sight with ``leader_info="measured"``, no message received with
``leader_info="communicated"`` (the thesis's O2F1). Its behaviour goes beyond the
thesis's stop: the follower drives to the leader's last known position, where it will
usually see it again (the leader went through a door), and stops there only if not.

The leader's pose and velocities come from the measurement through the α-β tracker of
the Ch. 3 experts (or from ``leader_state`` / ``leader_estimate`` fields). The closed
loop uses the static-FL forms (Eq. 5.6, 5.8) by default, which have no singularity at
v3 = 0; ``form="dynamic"`` runs the dynamic forms (Eq. 5.10, 5.12) with the extension
ξ = v3 continued from the last command, and the static ones while |ξ| < 0.1 m/s, as
the hybrid of Ch. 3 does. Every follower's speed passes the braking-distance governor
(:mod:`controllers.navigation.safety`), which credits a team mate (or the leader)
moving away with its own braking distance. Two options go beyond the thesis (both off by
default): ``stop_outlines`` counts a known robot also where it would stop if it braked
now (a mate crossing the follower's way), and ``hold_heading`` holds the heading for a
step where the commanded turn sweeps the body at an echo faster than it can brake (the
governed speed below what one step of braking reaches).

Each follower broadcasts its measured pose and speed on the team channel; that is the
only thing it sends, and the channel's reference slots the only thing it receives.

:class:`ShieldedPolicy` wraps any batched policy (a learned one) with this expert as a
safety shield: in obstacle and wall states the expert's action replaces the policy's,
and (beyond the thesis) the policy sees the team's reference in place of its nominal slot.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.navigation.behaviours import point_control, wall_target
from controllers.navigation.des import FOLLOWER_BEHAVIOURS, SupervisedDES, follower_des
from controllers.navigation.extended import (
    ExtendedGains,
    obstacle_dynamic_command,
    obstacle_static_command,
    wall_dynamic_command,
    wall_static_command,
)
from controllers.navigation.formation import MODE_SETTLING, TeamChannel
from controllers.navigation.perception import (
    KIND_CONTACT,
    KIND_NONE,
    PerceptionConfig,
    mates_in_way,
    perceive,
    robot_echoes,
    track_wall,
)
from controllers.navigation.planner import world_walls
from controllers.navigation.safety import EchoMemory, Governor, check_memory_steps
from controllers.state import pair_state
from formation_env.kinematics import scale_velocity, wrap_angle

__all__ = [
    "FOLLOWER_STATES",
    "FORMS",
    "DESFollowerExpert",
    "FollowerConfig",
    "ShieldedPolicy",
    "des_expert",
]

#: Forms of the extended controllers (Sec. 5.3): static or dynamic feedback linearization.
FORMS = ("static", "dynamic")
#: Follower DES states in code order: O = code // 2 + 1, F = code % 2 + 1.
FOLLOWER_STATES = ("O1F1", "O1F2", "O2F1", "O2F2", "O3F1", "O3F2")
#: Below this |ξ| the dynamic form hands over to the static one: Eq. 5.10 and 5.12 are
#: singular at ξ = 0 (the hybrid of Ch. 3 switches the same way) [m/s].
_XI_SWITCH = 0.1
#: Below this governed speed a follower held back counts as stuck [m/s].
_CRAWL = 0.1
#: Per-world arrays of :class:`DESFollowerExpert` that one episode changes.
_EPISODE_STATE = (
    "time", "unseen", "free_for", "xi", "v2", "ob", "ob_mate", "ob_dir", "ob_round",
    "blocked_for", "stuck_for", "backing", "back_blocked", "wall_point", "wall_dir", "wall_side",
    "last_seen", "seen", "target", "target_vel", "reference",
)  # fmt: skip
#: A follower this near a reference standing still has reached it [m].
_ARRIVED = 0.08
#: Heading gain driving at a reference standing still [1/s].
_TURN_GAIN = 1.5
#: Top speed driving at a reference standing still [m/s].
_SETTLE_SPEED = 0.3
#: An echo this near the line of the wall alongside is on that wall [m].
_ON_WALL = 0.2


def _follower_perception() -> PerceptionConfig:
    return PerceptionConfig(
        obstacle_range=0.6, wall_range=0.6, release_margin=0.25, ahead_angle=1.2, release_angle=0.3,
        release_after=1.0,
    )  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class FollowerConfig:
    """Settings of the DES follower expert.

    Attributes:
        formation: Expert name of the formation-keeping law (state O1F2).
        form: ``"static"`` (Eq. 5.6, 5.8: output the offset point) or ``"dynamic"``
            (Eq. 5.10, 5.12: the origin, with the dynamic extension ξ = v3 integrated
            from a3 and the wall's virtual robot speed v2 from a2; below |ξ| = 0.1 m/s,
            where they are singular, the static forms) in O3F2 and O2F2.
        obstacle_clearance: d23^d of a team mate avoided as an obstacle (Eq. 5.5–5.6):
            its radius + robot radius + this [m]. A static obstacle is rounded at the
            distance the follower was held back at, at least robot radius + 0.1 m.
        block_margin: A team mate is in the way when the line to the reference passes
            within two robot radii + this of it [m].
        block_after: The governor holding the follower back this long (below half its
            command, for a static echo) signals an obstacle (β1) [s].
        dwell: The way to the reference clear this long ends obstacle avoidance (β3) [s].
        d_wall: Distance held from a wall in O2F2 / O2F1 [m].
        wall_speed: Slide speed of the lone wall follower (O2F1) [m/s].
        leader_margin: Echoes within robot radius + this of the tracked leader are the
            leader [m].
        team_margin: Echoes within robot radius + this of a team mate's broadcast
            position are that team mate [m].
        mate_gap: A team mate coming closer than this gap on the way to the reference
            is an obstacle (β1); one farther off, or not closing in, is left to the
            governor [m].
        yield_after: Held back this long next to a team mate of lower index, or
            within a metre in front of its leader and facing it, a follower backs off
            (jams between team mates resolve by rank; the leader has way over all) [s].
        yield_time: ... for this long, reversing slowly [s].
        recovery_speed: Speed of the leader-lost search (O1F1) [m/s].
        track_gain: Gain of the tracking of the team channel's reference point in
            formation keeping (O1F2) [1/s].
        track_offset: Offset of the point that tracks it [m].
        feed_forward_tau: Time constant of the low-pass on the reference's velocity,
            the tracking's feed-forward [s].
        stop_distance: The speed governor keeps the body this far from every echo in
            its way [m].
        brake_gain: Governor bound v ≤ brake_gain · free travel near contact [1/s].
        echo_memory: Control steps of sonar echoes the governor remembers [-].
        hold_heading: Hold the heading (ω = 0) for a step where the commanded turn
            brings the governed speed below what one step of braking reaches and driving
            straight on allows more (the turn would swing the body at an echo, a door
            jamb or a team mate, faster than it can stop).
        stop_outlines: The governor counts the leader and each team mate also where it
            would stop if it braked now (its braking distance on along its heading, less
            the part away along the follower's heading): a mate crossing the follower's
            way is braked for before it gets there.
        wall_smoothing: Low-pass factor of the followed wall's refitted direction [-].
        gains: Extended-controller gains.
        perception: Sonar event thresholds and the geometry source (``"map"``: the
            privileged map-aided ablation).
    """

    formation: str = "hybrid"
    form: str = "static"
    obstacle_clearance: float = 0.3  # [m]
    block_margin: float = 0.1  # [m]
    block_after: float = 0.3  # [s]
    dwell: float = 0.5  # [s]
    d_wall: float = 0.5  # [m]
    wall_speed: float = 0.3  # [m/s]
    leader_margin: float = 0.3  # [m]
    team_margin: float = 0.25  # [m]
    mate_gap: float = 0.35  # [m]
    yield_after: float = 1.5  # [s]
    yield_time: float = 1.5  # [s]
    recovery_speed: float = 0.3  # [m/s]
    track_gain: float = 0.8  # [1/s]
    track_offset: float = 0.15  # [m]
    feed_forward_tau: float = 0.3  # [s]
    stop_distance: float = 0.05  # [m]
    brake_gain: float = 1.0  # [1/s]
    echo_memory: int = 10  # [steps]
    hold_heading: bool = False
    stop_outlines: bool = False
    wall_smoothing: float = 0.8  # [-]
    gains: ExtendedGains = field(default_factory=lambda: ExtendedGains(c=1.5))
    perception: PerceptionConfig = field(default_factory=_follower_perception)

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise ValueError(f"FollowerConfig.form must be one of {FORMS}, got {self.form!r}")
        for name in (
            "obstacle_clearance",
            "block_margin",
            "block_after",
            "dwell",
            "d_wall",
            "wall_speed",
            "leader_margin",
            "team_margin",
            "mate_gap",
            "yield_after",
            "yield_time",
            "recovery_speed",
            "track_gain",
            "track_offset",
            "stop_distance",
            "brake_gain",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0.0):
                raise ValueError(f"FollowerConfig.{name} must be finite and > 0, got {value!r}")
        check_memory_steps(self.echo_memory, "FollowerConfig.echo_memory")
        for name in ("hold_heading", "stop_outlines"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(
                    f"FollowerConfig.{name} must be a bool, got {getattr(self, name)!r}"
                )
        tau = self.feed_forward_tau
        if isinstance(tau, bool) or not (isinstance(tau, (int, float)) and 0.0 <= tau < np.inf):
            raise ValueError(
                f"FollowerConfig.feed_forward_tau must be finite and >= 0, got {tau!r}"
            )
        if not 0.0 <= self.wall_smoothing < 1.0:
            raise ValueError(
                f"FollowerConfig.wall_smoothing must be in [0, 1), got {self.wall_smoothing!r}"
            )


class DESFollowerExpert:
    """DES-supervised followers for a FormationEnv or FormationVectorEnv.

    Args:
        env: The env: its ``obs_layout``, ``config`` (map, robot, sonar, dt), agents,
            and its ``scripted_leader`` (a DES leader's team channel is joined).
        config: Expert settings.

    Attributes:
        des: Supervised ``O ∥ F`` of every follower, batch shape (B, N).
        channel: The team channel joined, or None (nominal slots).
    """

    def __init__(self, env: Any, config: FollowerConfig | None = None) -> None:
        from controllers.expert import expert_policy

        cfg = FollowerConfig() if config is None else config
        self.layout = dict(env.obs_layout)
        self.D = max(s.stop for s in self.layout.values())
        self.agents = list(getattr(env, "possible_agents", None) or env.agents)
        self.followers = [a for a in self.agents if a.startswith("follower_")]
        self.rows = np.array([self.agents.index(a) for a in self.followers], dtype=np.int64)
        self.N = N = len(self.followers)
        self.B = B = getattr(env, "num_envs", 1)
        env_cfg = env.config
        self.dt = env_cfg.dt
        self.robot = env_cfg.robot
        self.walls = world_walls(env_cfg.world)
        self.max_range = env_cfg.sonar.max_range
        self.communicated = env_cfg.leader_info == "communicated"
        self.config = cfg = dataclasses.replace(
            cfg, perception=dataclasses.replace(cfg.perception, max_range=self.max_range)
        )
        self.inner = expert_policy(cfg.formation, env)
        self._env = env if cfg.perception.geometry == "map" else None
        # the leader's channel is looked up through the env each time (never held): a
        # copy of the expert made with its env (the env's reset does one) must read the
        # channel that env's leader writes, not a frozen copy of it
        self._source = env
        self.slots = np.asarray(env_cfg.slots, float)
        plant, sup = follower_des()
        self.des = SupervisedDES(plant, sup, FOLLOWER_BEHAVIOURS, (B, N))
        self.memory = EchoMemory((B, N), cfg.echo_memory, self.max_range, env_cfg.sonar.min_range)
        self.governor = Governor(
            radius=self.robot.radius, a_max=self.robot.a_max, dt=self.dt,
            gain=cfg.brake_gain, gap=cfg.stop_distance,
        )  # fmt: skip
        self.time = np.zeros((B, N))
        self.unseen = np.zeros((B, N))  # time the leader has been unseen [s]
        self.free_for = np.zeros((B, N))  # time the obstacle / wall has not mattered [s]
        self.xi = np.zeros((B, N))  # dynamic extension ξ = v3 of the dynamic forms [m/s]
        self.v2 = np.zeros((B, N))  # speed of the wall's virtual robot (dynamic form) [m/s]
        self.ob = np.zeros((B, N, 3))  # remembered obstacle [cx, cy, radius]
        self.ob_mate = np.full((B, N), -1, dtype=np.int64)  # a team mate as the obstacle
        self.ob_dir = np.ones((B, N))  # +1: round it counterclockwise, −1: clockwise
        self.ob_round = np.ones((B, N))  # radius it is rounded at [m]
        self.blocked_for = np.zeros((B, N))  # time the governor has held it back [s]
        self.stuck_for = np.zeros((B, N))  # time held back by anything [s]
        self.backing = np.zeros((B, N))  # time left backing off for a team mate [s]
        self.back_blocked = np.zeros((B, N))  # time backing off without moving [s]
        self.wall_point = np.zeros((B, N, 2))
        self.wall_dir = np.zeros((B, N, 2))
        self.wall_side = np.zeros((B, N))
        self.last_seen = np.zeros((B, N, 2))
        self.seen = np.zeros((B, N), dtype=bool)
        self.target = np.zeros((B, N, 2))  # this step's reference point [m]
        self.target_vel = np.zeros((B, N, 2))  # its velocity, low-passed [m/s]
        self.reference = np.zeros((B, N, 3))  # this step's reference slot (d*, β*, θ*)
        self._governed: dict[str, Any] | None = None  # this step's governor settings
        # a world's episode state as built: reset restores it (nothing carries over)
        self._fresh = {name: getattr(self, name).copy() for name in _EPISODE_STATE}

    @property
    def channel(self) -> TeamChannel | None:
        """The team channel of the env's DES leader, or None (no such leader)."""
        channel = getattr(getattr(self._source, "scripted_leader", None), "channel", None)
        ok = isinstance(channel, TeamChannel) and channel.pose.shape[:2] == (self.B, self.N)
        return channel if ok else None

    # ------------------------------------------------------------------ episodes
    def reset(self, worlds: NDArray | None = None) -> None:
        """Forget the DES states and memories (all worlds, or a mask/indices of worlds)."""
        if worlds is None:
            mask = np.ones(self.B, dtype=bool)
        else:
            w = np.asarray(worlds)
            mask = w.astype(bool) if w.dtype == bool else np.isin(np.arange(self.B), w)
        m2 = np.broadcast_to(mask[:, None], (self.B, self.N))
        self.des.reset(m2)
        self.memory.reset(mask)
        for name, fresh in self._fresh.items():
            getattr(self, name)[mask] = fresh[mask]
        if mask.all():
            self.inner.reset()
        else:
            self.inner.controller.reset(m2)
            if self.inner.tracker.seen is not None:
                self.inner.tracker.reset(m2)

    # ------------------------------------------------------------------ API
    def __call__(self, obs: dict[str, NDArray]) -> dict[str, NDArray[np.float32]]:
        """Actions of one env's followers: {agent: (2,) float32}."""
        missing = [a for a in self.followers if a not in obs]
        if missing:
            raise ValueError(f"obs lacks the followers {missing}")
        batch = np.zeros((1, len(self.agents), self.D))
        for i, a in enumerate(self.agents):
            if a in obs:
                batch[0, i] = obs[a]
        act = self.act_batch(batch)
        return {a: act[0, i] for i, a in enumerate(self.agents) if a in self.followers}

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """Actions for every follower of every world: obs (B, A, D) → actions (B, A, 2).

        Args:
            obs: Observations, shape (B, A, D).
            done: Worlds just reset, shape (B,): their automata and memories restart.

        Raises:
            ValueError: ``obs`` is not (B, A, D) of this env, or not finite.
        """
        obs = np.asarray(obs, dtype=float)
        want = (self.B, len(self.agents), self.D)
        if obs.shape != want:
            raise ValueError(f"obs must have shape {want} (B, A, D), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            b, a = np.argwhere(~np.isfinite(obs))[0][:2]
            raise ValueError(f"obs of agent {self.agents[a]!r} in world {b} is not finite")
        if done is not None and np.any(done):
            self.reset(np.asarray(done, bool))
        rows = obs[:, self.rows]
        self.time += self.dt
        own, ranges = rows[..., self.layout["pose"]], rows[..., self.layout["sonar"]]
        ps = self.inner.pair_state(rows)
        visible = self._visible(rows)
        self._references(ps, rows)
        self._broadcast(own, rows[..., self.layout["velocity"]])
        skip, moving = self._known_echoes(own, ranges, ps)
        self.memory.update(own, ranges, moving=skip)
        self._events(own, ranges, skip, visible, ps, moving[0][..., :16, :])
        v, w = self._behave(ps, own, ranges)
        rob = self.robot
        v, w = scale_velocity(v, w, rob.v_max, rob.w_max)
        wanted = v
        governed = dict(moving=moving, static_share=1.0 if self.channel is not None else None)
        self._governed = governed  # this step's echoes, for the shielded policy's speeds
        v = self.memory.govern(v, w, own, self.governor, **governed)
        if self.config.hold_heading:
            v, w = self._hold_heading(rows, own, wanted, v, w, governed)
        held = (np.abs(wanted) > 0.05) & (
            np.abs(self.memory.static_bound) < 0.5 * np.abs(wanted)
        )  # the walls and furniture hold it back
        self.blocked_for = np.where(held, self.blocked_for + self.dt, 0.0)
        # held back to a crawl: a follower slowed behind a mate that drives on is not
        stuck = (np.abs(wanted) > 0.05) & (np.abs(v) < np.minimum(0.5 * np.abs(wanted), _CRAWL))
        self.stuck_for = np.where(stuck, self.stuck_for + self.dt, 0.0)
        v, w = self._yield(
            own, v, w, ps.leader_pose, self.unseen < self.config.perception.lost_after
        )
        back = self.backing > 0.0
        if back.any():  # backing off for a mate is governed too (by the echoes behind)
            v = np.where(back, self.memory.govern(v, w, own, self.governor, **governed), v)
        shut = back & (np.abs(v) < 0.02)  # backing off, but held where it is
        self.back_blocked = np.where(shut, self.back_blocked + self.dt, 0.0)
        self.xi = v.copy()  # the dynamic forms continue from the command
        act = np.zeros((self.B, len(self.agents), 2), dtype=np.float32)
        act[:, self.rows] = np.clip(np.stack([v / rob.v_max, w / rob.w_max], -1), -1, 1)
        return act

    def _hold_heading(
        self, rows: NDArray, own: NDArray, wanted: NDArray, v: NDArray, w: NDArray,
        governed: dict[str, Any],
    ) -> tuple[NDArray, NDArray]:  # fmt: skip
        """Hold the heading where the commanded turn brings what the robot cannot stop for.

        The governor bounds v over the headings the turn sweeps while braking; when that
        bound is below the least speed the robot can brake to this step (its speed less
        ``a_max dt``), the turn swings the body at an echo faster than it can stop. Where
        driving straight on is safer (a higher bound), the follower does that this step
        (ω = 0) and turns once it has slowed (``FollowerConfig.hold_heading``; beyond
        the thesis).
        """
        rob = self.robot
        now = np.abs(rows[..., self.layout["velocity"]][..., 0])
        late = (np.abs(v) < now - rob.a_max * self.dt - 1e-9) & (w != 0.0)
        if not late.any():
            return v, w
        bound = self.memory.static_bound.copy()
        straight = self.memory.govern(wanted, np.zeros_like(w), own, self.governor, **governed)
        better = late & (np.abs(straight) > np.abs(v))
        self.memory.static_bound = np.where(better, self.memory.static_bound, bound)
        return np.where(better, straight, v), np.where(better, 0.0, w)

    def govern(self, obs: NDArray, actions: NDArray) -> NDArray[np.float32]:
        """Any followers' actions (B, A, 2) through this step's speed governor.

        The governor the expert's own speeds passed this step: the remembered static
        echoes and this step's echoes on the leader and team mates, each credited with
        that robot's speed. Call after :meth:`act_batch` of the same step (it stores
        the echoes).

        Raises:
            RuntimeError: :meth:`act_batch` has not run yet.
        """
        if self._governed is None:
            raise RuntimeError("govern needs this step's echoes: call act_batch first")
        rob = self.robot
        act = np.asarray(actions, dtype=np.float32).copy()
        own = np.asarray(obs, dtype=float)[:, self.rows][..., self.layout["pose"]]
        v = act[:, self.rows, 0] * rob.v_max
        w = act[:, self.rows, 1] * rob.w_max
        gv = self.memory.govern(v, w, own, self.governor, **self._governed)
        act[:, self.rows, 0] = np.clip(gv / rob.v_max, -1.0, 1.0)
        return act

    def with_reference(self, obs: NDArray) -> NDArray:
        """``obs`` (B, A, D) with each follower's slot fields holding this step's reference.

        The reference is the one the expert tracks in formation keeping (O1F2), from the
        DES leader's team channel: ``slot`` becomes ``(d*, β*, θ^d)`` (the reference point
        seen from the expert's estimate of the leader) and ``slot_ego``, when the layout
        has it, that point in the follower's own frame from its measured ``pose`` (still
        zeros while a measured leader is not visible, as the env writes it). Worlds whose
        leader sent no reference (or an env without a DES leader) keep their rows as
        given. Nothing is recomputed: call after :meth:`act_batch` of the same step.

        Returns:
            A copy of ``obs``, its dtype kept.
        """
        out = np.array(obs, copy=True)
        ch = self.channel
        if ch is None or not ch.sent.any():
            return out
        L, sent = self.layout, ch.sent
        rows = out[:, self.rows].astype(float)
        rows[..., L["slot"]] = np.where(sent[:, None, None], self.reference, rows[..., L["slot"]])
        if "slot_ego" in L:
            own = rows[..., L["pose"]]
            rel = self.target - own[..., :2]
            c, s = np.cos(own[..., 2]), np.sin(own[..., 2])
            ego = np.stack(
                [c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], -1
            )
            ego = np.where(self._visible(rows)[..., None], ego, 0.0)
            rows[..., L["slot_ego"]] = np.where(sent[:, None, None], ego, rows[..., L["slot_ego"]])
        out[:, self.rows] = rows
        return out

    def states(self, world: int = 0) -> list[str]:
        """DES state name of every follower of one world."""
        return [FOLLOWER_STATES[int(q)] for q in self.des.state[world]]

    # ------------------------------------------------------------------ steps
    def _visible(self, rows: NDArray) -> NDArray:
        """Whether each follower has fresh leader information this step."""
        if self.communicated:
            return np.ones(rows.shape[:2], dtype=bool)
        return rows[..., self.layout["leader_visible"]][..., 0] > 0.5

    def _references(self, ps: Any, rows: NDArray) -> None:
        """This step's reference point and slot of every follower.

        With a DES leader the reference is the point it sent, in the world frame (the
        follower knows its own pose); the slot ``(d*, β*)`` the formation law holds is
        that point seen from the follower's own estimate of the leader, so that an
        error of that estimate moves the slot, not the point. Otherwise the nominal
        slot from the observation, and the point it gives.
        """
        nominal = rows[..., self.layout["slot"]]
        lp = ps.leader_pose
        ang = lp[..., 2] + nominal[..., 1]
        target = lp[..., :2] + nominal[..., 0:1] * np.stack([np.cos(ang), np.sin(ang)], -1)
        ref = nominal.copy()
        ch = self.channel
        vel = np.zeros_like(target)
        if ch is not None:
            sent = ch.sent[:, None, None]
            target = np.where(sent, ch.target, target)
            vel = np.where(sent, ch.target_vel, 0.0)
        # the feed-forward low-passed: a reference laid from the leader's measured pose
        # jitters by centimetres a step, and the offset point turns that into ω beyond
        # w_max, which the curvature-keeping scaling pays for with speed
        a = self.dt / (self.config.feed_forward_tau + self.dt)
        self.target_vel = self.target_vel + a * (vel - self.target_vel)
        if ch is not None:
            rel = target - lp[..., :2]
            ref[..., 0] = np.linalg.norm(rel, axis=-1)
            ref[..., 1] = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - lp[..., 2])
        self.reference = ref
        self.target = target

    def _broadcast(self, own: NDArray, vel: NDArray) -> None:
        ch = self.channel
        if ch is not None:
            ch.pose[:] = own
            ch.vel[:] = vel
            ch.heard[:] = True

    def _known_echoes(self, own: NDArray, ranges: NDArray, ps: Any) -> tuple[NDArray, tuple]:
        """Echoes on the leader or a team mate: skipped by perception, not remembered.

        Returns the skip mask (B, N, 16) and the governor's moving echoes, each credited
        with the speed along the follower's heading of the robot it lies on
        (:func:`~controllers.navigation.perception.robot_echoes`).
        """
        cfg, N = self.config, self.N
        ch = self.channel
        mates = ch.pose if ch is not None and N > 1 else np.zeros((self.B, 0, 3))
        mates_vel = ch.vel if ch is not None and N > 1 else np.zeros((self.B, 0, 2))
        return robot_echoes(
            own, ranges, self.max_range, ps.leader_pose, ps.leader_vel,
            self.unseen < cfg.perception.lost_after, mates, mates_vel, self.robot.radius,
            cfg.leader_margin, cfg.team_margin,
            self.robot.a_max if cfg.stop_outlines else np.inf, self.dt,
        )  # fmt: skip

    def _mate_in_way(self, own: NDArray) -> NDArray:
        """The nearest team mate closing in on the way to the reference within obstacle
        range (index (B, N), -1 for none; :func:`mates_in_way`).

        Only a team mate coming closer: one driving ahead in the same lane is the
        governor's business (it credits the mate's own braking distance).
        """
        ch, B, N = self.channel, self.B, self.N
        if ch is None or N < 2:
            return np.full((B, N), -1, dtype=np.int64)
        r = self.robot.radius
        return mates_in_way(
            own, self.target, ch.pose, ch.vel, 2 * r + self.config.block_margin, 2 * r,
            self.config.mate_gap,
        )  # fmt: skip

    def _events(
        self, own: NDArray, ranges: NDArray, skip: NDArray, visible: NDArray, ps: Any,
        hits: NDArray,
    ) -> None:  # fmt: skip
        """Events of every follower from its percepts (``hits``: its sonars' echo points,
        (B, N, 16, 2)), fired through its DES.

        β1 fires when the follower is held back: the speed governor has cut its command
        by half for ``block_after`` because of a static echo it perceives as an obstacle
        (or a team mate closes in on its way), and the straight way to its reference is
        not clear. β3 leaves the obstacle state once that way is clear (or the obstacle
        is behind it) for ``dwell``; the wall state once the reference no longer pulls it
        into the wall for ``release_after``. β2 fires when a wall alongside is nearer the
        reference than ``d_wall``. Triggering on what actually stops the robot, not on
        every echo nearby, keeps the DES out of the way of a follower that tracks a
        reference laid clear of walls and furniture.
        """
        cfg, pc, r = self.config, self.config.perception, self.robot.radius
        B, N = self.B, self.N
        o_state, f_state = divmod(self.des.state, 2)  # FOLLOWER_STATES: O1F1, O1F2, ...
        in_o2, in_o3, in_f2 = o_state == 1, o_state == 2, f_state == 1
        self.unseen = np.where(visible, 0.0, self.unseen + self.dt)
        self.last_seen = np.where(visible[..., None], ps.leader_pose[..., :2], self.last_seen)
        self.seen |= visible
        gamma1 = in_f2 & (self.unseen > pc.lost_after)
        gamma2 = ~in_f2 & visible
        M = B * N
        circles = self._env.circles if self._env is not None else np.zeros((B, 0, 3))
        ob, kind, wall, side = perceive(
            own.reshape(M, 3), ranges.reshape(M, 16), skip.reshape(M, 16),
            np.full(M, pc.obstacle_range + pc.release_margin),
            (pc.ahead_angle + pc.release_angle * in_o3).reshape(M),
            np.where(self.xi >= 0.0, 1.0, -1.0).reshape(M),
            (pc.wall_range + pc.release_margin * in_o2).reshape(M),
            pc, np.repeat(np.arange(B), N), circles, self.walls, r, hits.reshape(M, 16, 2),
        )  # fmt: skip
        ob, kind = ob.reshape(B, N, 3), kind.reshape(B, N)
        wall, side = wall.reshape(B, N, 5), side.reshape(B, N)
        p, t = own[..., :2], self.target
        clear = self._clear_way(own, t)
        ch = self.channel
        mapped = np.zeros((B, N), dtype=bool)  # the leader checked the way on its map
        if ch is not None:
            mapped = ch.clear & ch.sent[:, None]
        # obstacles: a static one holding the follower back where the way is not known
        # free, or a team mate closing in (without a team channel: with one, references
        # are kept apart and the governor alone keeps team mates off)
        # an echo on the wall alongside (the one perceived, or the one followed) is the
        # wall's business (β2), not an obstacle: noisy ranges off a flat wall read as
        # contacts ahead
        have_wall = side != 0
        wp, wd = wall[..., :2], wall[..., 2:4]
        normal = np.stack([-wd[..., 1], wd[..., 0]], -1) * side[..., None]  # toward the wall
        followed = np.stack([-self.wall_dir[..., 1], self.wall_dir[..., 0]], -1)
        off = np.abs(np.sum((ob[..., :2] - wp) * normal, -1)) - ob[..., 2]  # its surface
        off_followed = np.abs(np.sum((ob[..., :2] - self.wall_point) * followed, -1)) - ob[..., 2]
        on_wall = (have_wall & (off < _ON_WALL)) | (in_o2 & (off_followed < _ON_WALL))
        held = (self.blocked_for >= cfg.block_after) & ~clear & ~mapped & (kind != KIND_NONE)
        held &= ~on_wall
        mate = self._mate_in_way(own)
        use_mate = (mate >= 0) & ~held & ~mapped
        blocking = held | use_mate
        is_mate = self.ob_mate >= 0
        if ch is not None and is_mate.any():  # a team mate avoided: follow its broadcasts
            idx = np.clip(self.ob_mate, 0, N - 1)
            self.ob[..., :2] = np.where(
                is_mate[..., None], np.take_along_axis(ch.pose[..., :2], idx[..., None], 1),
                self.ob[..., :2],
            )  # fmt: skip
        near = (kind != KIND_NONE) & ~is_mate
        near &= np.linalg.norm(ob[..., :2] - self.ob[..., :2], axis=-1) < 0.5
        refresh = in_o3 & near
        self.ob[refresh] = 0.8 * self.ob[refresh] + 0.2 * ob[refresh]
        behind = np.sum((self.ob[..., :2] - p) * (t - p), -1) <= 0.0
        mate_gap = np.linalg.norm(self.ob[..., :2] - p, axis=-1) - 2 * r
        released = np.where(is_mate, mate_gap > cfg.mate_gap + 0.2, clear | behind | mapped)
        self.free_for = np.where(in_o3 & ~released, 0.0, self.free_for)
        # held back while rounding it: round it wider
        self.ob_round += np.where(in_o3 & (self.blocked_for > 0.0), 0.2 * self.dt, 0.0)
        # walls: one alongside that the reference would pull the follower into
        t_room = -np.sum((t - wp) * normal, -1)  # the reference's distance, robot's side
        # (not where the leader's map shows the straight way to the reference free: the
        # team layer lays references clear of walls, and the governor keeps the body off)
        wall_needed = have_wall & (t_room < cfg.d_wall - 0.1) & ~mapped
        pulled = have_wall & (t_room < cfg.d_wall - 0.05) & ~mapped
        self.free_for = np.where(in_o2 & pulled, 0.0, self.free_for)
        self.free_for += self.dt
        beta3 = (in_o3 & (self.free_for >= cfg.dwell)) | (
            in_o2 & (self.free_for >= pc.release_after)
        )
        beta1 = ~in_o3 & blocking
        if beta1.any():  # remember the obstacle avoided
            # a flat face (a contact point): a body of default radius behind it
            flat = kind == KIND_CONTACT
            ray = ob[..., :2] - p
            ray = ray / np.maximum(np.linalg.norm(ray, axis=-1, keepdims=True), 1e-9)
            ob = ob.copy()
            ob[..., :2] = np.where(flat[..., None], ob[..., :2] + pc.default_radius * ray,
                                   ob[..., :2])  # fmt: skip
            ob[..., 2] = np.where(flat, pc.default_radius, ob[..., 2])
            self.ob[beta1] = np.where(use_mate[..., None], 0.0, ob)[beta1]
            if ch is not None:
                mp = np.take_along_axis(ch.pose[..., :2], np.clip(mate, 0, N - 1)[..., None], 1)
                sel = beta1 & use_mate
                self.ob[sel, :2], self.ob[sel, 2] = mp[sel], r
            self.ob_mate[beta1] = np.where(use_mate, mate, -1)[beta1]
            self.ob_dir[beta1] = self._way_round(p, t, ps.leader_pose[..., :2])[beta1]
            radius = np.linalg.norm(p - self.ob[..., :2], axis=-1)  # round it where it is
            self.ob_round[beta1] = np.maximum(radius, self.ob[..., 2] + r + 0.1)[beta1]
            self.free_for[beta1] = 0.0
        beta2 = ~in_o3 & ~in_o2 & ~beta1 & wall_needed
        if beta2.any():
            self.wall_point[beta2], self.wall_dir[beta2] = wp[beta2], wd[beta2]
            self.wall_side[beta2] = side[beta2]
            self.free_for[beta2] = 0.0
        track = in_o2 & have_wall
        if track.any():
            pt, d = track_wall(
                self.wall_point[track], self.wall_dir[track], wp[track], wd[track],
                cfg.wall_smoothing,
            )  # fmt: skip
            self.wall_point[track], self.wall_dir[track] = pt, d
        des = self.des
        for name, where in (("gamma1", gamma1), ("gamma2", gamma2), ("beta1", beta1),
                            ("beta2", beta2), ("beta3", beta3 & ~beta1 & ~beta2)):  # fmt: skip
            des.fire(name, where, self.time)
        for name in ("gamma3", "beta4", "beta5"):
            des.fire(name, True, self.time)
        left = des.state // 2 != 2  # left O3: forget a team mate as the obstacle
        self.ob_mate[left] = -1

    def _clear_way(self, own: NDArray, target: NDArray) -> NDArray:
        """Whether the remembered static echoes leave the straight way to the target free.

        The governor's free travel facing the target: free for at least
        ``min(distance, 1 m)`` (the reference moves; a metre is what matters now).
        """
        rob = self.robot
        d = target - own[..., :2]
        dist = np.linalg.norm(d, axis=-1)
        facing = own.copy()
        facing[..., 2] = np.arctan2(d[..., 1], d[..., 0])
        need = np.minimum(dist, 1.0)
        # the governor's bound for a free travel f: v² / 2a + v dt = f / 2 (its share)
        a, dt = rob.a_max, self.dt
        v_need = -a * dt + np.sqrt((a * dt) ** 2 + a * need)
        probe = np.full(dist.shape, rob.v_max)
        self.memory.govern(probe, np.zeros_like(probe), facing,
                           dataclasses.replace(self.governor, gain=1e6))  # fmt: skip
        return self.memory.static_bound >= np.minimum(v_need, rob.v_max) - 1e-9

    def _way_round(self, p: NDArray, t: NDArray, leader: NDArray) -> NDArray:
        """The way round the remembered obstacle: the side its reference is on.

        Counterclockwise (+1) when the reference lies right of the line from the robot
        to the obstacle, clockwise (−1) otherwise.
        """
        c = self.ob[..., :2]
        cross = (c - p)[..., 0] * (t - p)[..., 1] - (c - p)[..., 1] * (t - p)[..., 0]
        return np.where(cross < 0.0, 1.0, -1.0)

    def _behave(self, ps: Any, own: NDArray, ranges: NDArray) -> tuple[NDArray, NDArray]:
        """The law bound to every follower's state (the hybrid for all, others by subset)."""
        cfg, r = self.config, self.robot.radius
        names = self.des.behaviour_names
        beh = self.des.behaviour_code()
        state = pair_state(
            ps.leader_pose, ps.leader_vel, own, self.reference,
            leader_acc=ps.leader_acc, follower_vel=ps.follower_vel,
        )  # fmt: skip
        v, w = self.inner.controller(state, self.dt)  # formation keeping, O1F2
        v, w = np.array(v, float), np.array(w, float)
        lp, lv, la = ps.leader_pose, ps.leader_vel, ps.leader_acc
        ch = self.channel
        fk = beh == names.index("formation_keeping")
        if ch is not None:  # the team's reference point: tracked from the own pose
            fk &= ch.sent[:, None]
            if fk.any():
                settling = ch.mode == MODE_SETTLING
                v[fk], w[fk] = self._track(own[fk], self.target[fk], self.target_vel[fk],
                                           lp[fk, 2], settling[fk])  # fmt: skip
        d_ref = self.reference[..., 0]
        av = beh == names.index("obstacle_avoidance_formation")
        if av.any():
            centre, rad = self.ob[av, :2], self.ob[av, 2]
            u2 = np.zeros((int(av.sum()), 2))
            heading2 = np.zeros(int(av.sum()))
            ch = self.channel
            mate = self.ob_mate[av]
            if ch is not None and (mate >= 0).any():
                b_idx = np.nonzero(av)[0]
                m = mate >= 0
                u2[m, 0] = ch.vel[b_idx[m], mate[m], 0]
                heading2[m] = ch.pose[b_idx[m], mate[m], 2]
            p2 = np.concatenate([centre, heading2[:, None]], -1)
            d23 = rad + r + cfg.obstacle_clearance
            xi = self.xi[av]
            # a static obstacle: Eq. 5.5-5.6 keep d13 = d* and d23 (the bearing relaxed);
            # their solution is where the leader's d*-circle cuts the obstacle's: the one
            # on the chosen side (Eq. 5.6 alone settles on the nearer one, which may be on
            # the wrong side of the obstacle). The follower slides round the obstacle's
            # circle toward it, then holds it until its way to the reference is clear.
            o = cfg.gains.offset
            vo, wo = self._round(
                own[av], centre, self.ob_round[av], self.ob_dir[av], lp[av, :2], d_ref[av],
                self.target[av], o,
            )  # fmt: skip
            static = (cfg.form == "static") | (np.abs(xi) < _XI_SWITCH)
            # the static law holds the offset point o ahead of the centre: heading at
            # the obstacle, the body trails it by o, so the point keeps o more
            vs, ws = obstacle_static_command(
                lp[av], lv[av], p2, u2, own[av],
                np.stack([d_ref[av], d23 + cfg.gains.offset], -1), cfg.gains,
            )  # fmt: skip
            if cfg.form == "dynamic" and (~static).any():
                a3, wd = obstacle_dynamic_command(
                    lp[av], lv[av], la[av], p2, u2, np.zeros_like(u2), own[av], xi,
                    np.stack([d_ref[av], d23], -1), cfg.gains,
                )  # fmt: skip
                vs = np.where(static, vs, self._integrate(xi, a3))
                ws = np.where(static, ws, wd)
            robot = mate >= 0
            v[av], w[av] = np.where(robot, vs, vo), np.where(robot, ws, wo)
        wf = beh == names.index("wall_following_formation")
        if wf.any():
            pt, dr, sd = self.wall_point[wf], self.wall_dir[wf], self.wall_side[wf]
            p2 = np.concatenate([pt, np.arctan2(dr[:, 1], dr[:, 0])[:, None]], -1)
            z_d = np.stack([d_ref[wf], np.full(len(sd), cfg.d_wall), -sd * np.pi / 2], -1)
            xi = self.xi[wf]
            static = (cfg.form == "static") | (np.abs(xi) < _XI_SWITCH)
            vs, ws, v2s = wall_static_command(lp[wf], lv[wf], p2, own[wf], z_d, cfg.gains)
            vmax = self.robot.v_max
            v2 = np.clip(v2s, -vmax, vmax)
            if cfg.form == "dynamic" and (~static).any():
                a3, wd, a2 = wall_dynamic_command(
                    lp[wf], lv[wf], la[wf], p2, self.v2[wf], own[wf], xi, z_d, cfg.gains
                )
                vs = np.where(static, vs, self._integrate(xi, a3))
                ws = np.where(static, ws, wd)
                v2 = np.where(static, v2, np.clip(self.v2[wf] + a2 * self.dt, -vmax, vmax))
            self.v2[wf] = v2
            self.wall_point[wf] = pt + (v2 * self.dt)[:, None] * dr  # slide, ω2 = 0
            v[wf], w[wf] = vs, ws
        lone = beh == names.index("wall_following")
        if lone.any():
            pt, dr, sd = self.wall_point[lone], self.wall_dir[lone], self.wall_side[lone]
            along = np.sum((own[lone, :2] - pt) * dr, -1)
            pt = pt + np.clip(along + 0.3, 0.0, cfg.wall_speed * self.dt)[:, None] * dr
            self.wall_point[lone] = pt
            target = wall_target(pt, dr, sd, cfg.d_wall)
            v[lone], w[lone] = point_control(
                own[lone], target, cfg.wall_speed * dr, 0.6, cfg.gains.offset, cfg.wall_speed
            )
        lost = beh == names.index("stationary")  # O1F1: the search for the leader
        if lost.any():
            # its reference from the team channel if any (the leader's trail), else the
            # place the leader was last seen
            goal = (self.target if self.channel is not None else self.last_seen)[lost]
            far = np.linalg.norm(goal - own[lost, :2], axis=-1) > 0.4
            vl, wl = point_control(
                own[lost], goal, np.zeros(2), 0.6, cfg.gains.offset, cfg.recovery_speed
            )
            # a reference is known once the leader sent one; a last-seen place once seen
            sent = None if self.channel is None else self.channel.sent[:, None]
            known = (self.seen if sent is None else np.broadcast_to(sent, lost.shape))[lost]
            go = far & known
            v[lost], w[lost] = np.where(go, vl, 0.0), np.where(go, wl, 0.0)
        ra = beh == names.index("reactive_avoidance")
        if ra.any():
            rg = ranges[ra]
            left, right = rg[:, 0:3].min(axis=1), rg[:, 5:8].min(axis=1)
            v[ra] = 0.1 * (rg[:, 2:6].min(axis=1) > 0.6)
            w[ra] = 0.5 * np.where(left > right, 1.0, -1.0)
        return v, w

    def _track(
        self, pose: NDArray, target: NDArray, vel: NDArray, heading: NDArray, settling: NDArray
    ) -> tuple[NDArray, NDArray]:
        """Track reference points moving at ``vel``: offset-point control (Eq. 2.8–2.9).

        The offset point aims ``o`` ahead of the reference along its motion (the
        leader's heading when it stands), so that the robot's centre, which trails
        its offset point by ``o``, settles on the reference itself. A reference that
        stands still, or that leads to a slot at the goal (``settling``), is driven at
        instead: turn toward it, drive, then face along the leader.
        """
        cfg = self.config
        speed = np.linalg.norm(vel, axis=-1, keepdims=True)
        still = np.stack([np.cos(heading), np.sin(heading)], -1)
        u = np.where(speed > 0.05, vel / np.maximum(speed, 1e-9), still)
        o = cfg.track_offset
        v, w = point_control(pose, target + o * u, vel, cfg.track_gain, o, self.robot.v_max)
        # a reference standing still (a via point, a slot at the goal): drive at it, turn
        # toward it first when it lies off the heading; offset-point control of a point
        # that does not move swings the body round it (ω saturating both ways)
        rel = target - pose[..., :2]
        dist = np.linalg.norm(rel, axis=-1)
        err = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - pose[..., 2])
        near = dist < _ARRIVED
        err = np.where(near, wrap_angle(heading - pose[..., 2]), err)  # settle: face along
        w_goto = np.clip(_TURN_GAIN * err, -self.robot.w_max, self.robot.w_max)
        v_goto = np.where(
            near,
            0.0,
            np.minimum(
                cfg.track_gain * dist + speed[..., 0], np.maximum(_SETTLE_SPEED, speed[..., 0])
            )
            * np.maximum(np.cos(err), 0.0) ** 2,
        )
        standing = (speed[..., 0] <= 0.05) | settling
        return np.where(standing, v_goto, v), np.where(standing, w_goto, w)

    def _round(
        self, pose: NDArray, centre: NDArray, radius: NDArray, way: NDArray,
        leader: NDArray, d13: NDArray, target: NDArray, o: float,
    ) -> tuple[NDArray, NDArray]:  # fmt: skip
        """Slide round an obstacle's circle (centre, radius) the way ``way`` (±1) to the
        point at ``d13`` from the leader, or, if the circles do not meet, to the point
        nearest the target; point control of a carrot at most 0.6 rad ahead."""
        p = pose[:, :2]
        phi_p = np.arctan2(p[:, 1] - centre[:, 1], p[:, 0] - centre[:, 0])
        rel = leader - centre
        D = np.maximum(np.linalg.norm(rel, axis=-1), 1e-9)
        meet = (D < radius + d13) & (D > np.abs(radius - d13))
        a = (radius**2 - d13**2 + D**2) / (2 * D)
        h = np.sqrt(np.maximum(radius**2 - a**2, 0.0))
        phi_l = np.arctan2(rel[:, 1], rel[:, 0])
        half = np.arctan2(h, a)  # the two meeting points at phi_l ± half
        phi_t = np.arctan2(target[:, 1] - centre[:, 1], target[:, 0] - centre[:, 0])
        ahead = lambda phi: np.mod(way * (phi - phi_p), 2 * np.pi)  # noqa: E731
        first = np.minimum(ahead(phi_l + half), ahead(phi_l - half))
        gap = np.where(meet, first, ahead(phi_t))
        gap = np.where(gap > 2 * np.pi - 0.05, 0.0, gap)  # just past it: stay
        phi = phi_p + way * np.minimum(gap, 0.6)
        carrot = centre + radius[:, None] * np.stack([np.cos(phi), np.sin(phi)], -1)
        return point_control(pose, carrot, np.zeros(2), 0.9, o, self.robot.v_max)

    def _yield(
        self, own: NDArray, v: NDArray, w: NDArray, leader: NDArray, known: NDArray
    ) -> tuple[NDArray, NDArray]:
        """Break a jam between team mates, or with the leader: the follower backs off for
        ``yield_time``.

        Within a metre of each other, the one of higher index gives way: it reverses
        slowly, straight, when it has been held back for ``yield_after`` itself, or when
        the other one has (it may be parked on its slot in the other's way). One whose
        way back is shut (it has backed off ``yield_after`` without moving) hands the
        turn to the other. A follower held back for ``yield_after`` within a metre in
        front of its leader (``leader`` (B, N, 3), where ``known``), facing it, gives
        way to it likewise: the two stood nose to nose for good, each braked for the
        other (beyond the thesis).
        """
        cfg, ch, N = self.config, self.channel, self.N
        rel = own[..., :2] - leader[..., :2]
        ahead = np.sum(rel * np.stack([np.cos(leader[..., 2]), np.sin(leader[..., 2])], -1), -1)
        facing = -np.sum(rel * np.stack([np.cos(own[..., 2]), np.sin(own[..., 2])], -1), -1)
        in_way = known & (np.linalg.norm(rel, axis=-1) < 1.0) & (ahead > 0.0) & (facing > 0.0)
        jam = in_way & (self.stuck_for >= cfg.yield_after) & (self.back_blocked < cfg.yield_after)
        if ch is not None and N > 1:
            d = np.linalg.norm(own[:, :, None, :2] - ch.pose[:, None, :, :2], axis=-1)
            earlier = np.tril(np.ones((N, N), bool), k=-1)[None]  # mates j < k
            close = d < 1.0
            near = close & earlier
            stuck = self.stuck_for >= cfg.yield_after
            mates = (stuck & np.any(near, axis=-1)) | np.any(near & stuck[:, None, :], axis=-1)
            # one that cannot back off (its way back is shut) hands the turn to the other
            cannot = self.back_blocked >= cfg.yield_after
            later = close & ~earlier & ~np.eye(N, dtype=bool)[None]  # mates j > k
            jam |= (mates & ~cannot) | np.any(later & cannot[:, None, :], axis=-1)
        self.backing = np.where(jam, cfg.yield_time, np.maximum(self.backing - self.dt, 0.0))
        back = self.backing > 0.0
        v = np.where(back, -0.15, v)
        w = np.where(back, 0.0, w)
        self.stuck_for[back] = 0.0
        return v, w

    def _integrate(self, xi: NDArray, a3: NDArray) -> NDArray:
        """ξ after one step of a3 within the acceleration and speed limits."""
        rob = self.robot
        return np.clip(xi + np.clip(a3, -rob.a_max, rob.a_max) * self.dt, -rob.v_max, rob.v_max)


class ShieldedPolicy:
    """Any batched policy behind the DES shield (Sec. 5.4.2).

    The expert runs alongside the policy every step (its automata and echo memory stay
    current). In the obstacle and wall states (where the supervisor enables β4/β5) the
    expert's action replaces the policy's; in every state the policy's speed passes
    through the braking-distance governor the expert's own speed passed that step
    (:meth:`DESFollowerExpert.govern`: the walls and furniture remembered, the leader
    and team mates credited with their speeds).

    With ``team_reference`` (the default) the policy also sees the team's reference in
    place of its nominal slot: its observation rows are
    :meth:`DESFollowerExpert.with_reference` of the step's observation, the ``slot`` and
    ``slot_ego`` fields holding the reference point the expert tracks (the team layer's
    trail slot, queue place or feasible slot at the goal), so a policy that tracks its
    slot fields (its own ones or the ``"tracking"`` features made from them) follows
    the team instead of a rigid slot through walls. This goes beyond the thesis's shield
    (Sec. 5.4.2, which hands the policy the observation as is). The expert itself always
    acts on the observation as given.

    With ``take_over_held`` (the default; it needs ``govern``) the expert also takes over
    a follower whose policy drives into what the governor stops: once the governor has
    held the policy's own command below half of it and below 0.1 m/s for the expert's
    ``block_after`` (as long as its own β1 waits), until that has been over for its
    ``dwell`` (as its β3). The policy's command is tested every step, also while the
    expert drives. The DES events follow the expert's own command, so a policy pressing
    against a wall the expert would not drive at never triggers them; without this the
    follower stays where the governor stopped it. This too goes beyond the thesis's
    shield.

    Args:
        policy: ``act_batch(obs (B, A, D)) -> actions (B, A, 2)`` or a callable of the same.
        expert: The :class:`DESFollowerExpert` of the same env.
        enabled: Override in obstacle and wall states (False: the policy's actions).
        govern: Also govern the policy's speed in the other states.
        team_reference: Hand the policy the team's reference in its slot fields (False:
            the observation as given, the nominal slot).
        take_over_held: Let the expert take over a follower whose policy the governor
            holds back (False: only in the obstacle and wall states).

    Attributes:
        overrides: Follower-steps whose action the expert replaced, so far.
        replaced: Followers whose action the expert gave this step, shape (B, N).
        held_for: Time the governor has held each follower's policy back [s], (B, N).
    """

    def __init__(
        self,
        policy: Any,
        expert: DESFollowerExpert,
        enabled: bool = True,
        govern: bool = True,
        *,
        team_reference: bool = True,
        take_over_held: bool = True,
    ) -> None:
        self.policy = getattr(policy, "act_batch", policy)
        self.expert = expert
        self.enabled = enabled
        self.govern = govern
        self.team_reference = team_reference
        self.take_over_held = take_over_held
        self.overrides = 0
        shape = (expert.B, expert.N)
        self.held_for = np.zeros(shape)  # time the governor has held the policy back [s]
        self.free_for = np.full(shape, np.inf)  # time since it last did so long [s]
        self.replaced = np.zeros(shape, dtype=bool)

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """The policy's actions, shielded."""
        ex = self.expert
        expert_act = ex.act_batch(obs, done)
        if done is not None and np.any(done):
            self.held_for[np.asarray(done, bool)] = 0.0
            self.free_for[np.asarray(done, bool)] = np.inf
        seen = ex.with_reference(obs) if self.team_reference else obs
        act = np.asarray(self.policy(seen), dtype=np.float32).copy()
        if not self.enabled:
            self.replaced = np.zeros_like(self.replaced)
            return act
        rows = ex.rows
        shield = ex.des.shield_mask()  # (B, N)
        mine = act[:, rows]
        theirs = expert_act[:, rows]
        if self.take_over_held and self.govern:
            # the policy's own command held back to a crawl by the governor (the
            # expert's own stuck test): the expert takes over until that has been over
            # for dwell
            wanted = np.abs(mine[..., 0]) * ex.robot.v_max
            got = np.abs(ex.govern(obs, act)[:, rows, 0]) * ex.robot.v_max
            held = (wanted > 0.05) & (got < np.minimum(0.5 * wanted, _CRAWL))
            self.held_for = np.where(held, self.held_for + ex.dt, 0.0)
            blocked = self.held_for >= ex.config.block_after
            self.free_for = np.where(blocked, 0.0, self.free_for + ex.dt)
            shield = shield | (self.free_for < ex.config.dwell)
        self.replaced = shield
        self.overrides += int(np.sum(shield & np.any(mine != theirs, -1)))
        act[:, rows] = np.where(shield[..., None], theirs, mine)
        return ex.govern(obs, act) if self.govern else act


def des_expert(env: Any, **settings: Any) -> DESFollowerExpert:
    """``expert_policy("des", env, **settings)``: settings are :class:`FollowerConfig` fields."""
    return DESFollowerExpert(env, FollowerConfig(**settings))
