"""The DES leader (thesis Sec. 5.2, 5.4.1): plan, navigate, avoid obstacles, follow walls.

``FormationConfig(leader="des")`` builds it through the env's leader registry
(:func:`make_des_leader`). It acts on the leader's own observation row, as a follower
acts on its own: noisy sonar ranges, its measured pose and velocity, the goal's range
and bearing. At each episode start it gets the map it plans on: the walls (in the
config's map) and that episode's circles (the ``obstacles`` map draws new ones per
episode), as the thesis's leader knows its office map. At its first step it plans
Voronoi/A* waypoints from its measured position to the goal (a map without a goal
gets the point opposite the start across the arena, and the leader patrols between
the two). Each step, for every world at once, it

1. senses with its sonars (:mod:`controllers.navigation.perception`),
2. turns the readings into DES events (β1 an obstacle blocking the way to the
   waypoint, β2 a wall blocking it, β3 free, α1 goal reached, α2 goal computed),
3. lets the supervised ``O ∥ G`` automaton (Table 5.1) take them, and
4. runs the behaviour bound to the new state: goal navigation (Eq. 2.8–2.9), goal
   navigation with obstacle avoidance (Eq. 5.1–5.2, clustered obstacles Eq. 5.3–5.4),
   wall following with the sliding virtual leader (Sec. 5.2.2), reactive avoidance, stop;
5. paces itself for its formation and sends its followers their reference slots
   (:mod:`controllers.navigation.formation`), and
6. passes its speed through the braking-distance governor
   (:mod:`controllers.navigation.safety`).

Map-aided perception (``LeaderConfig.perception.geometry = "map"``) is the explicit,
privileged ablation. :attr:`DESLeader.des` holds the automata (states, transition
counts, a bounded log) for Fig. 5.12 (a) and the chattering counts.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.navigation.behaviours import (
    bearing_from,
    cluster_target,
    orbit_command,
    point_control,
    single_obstacle_target,
    wall_target,
)
from controllers.navigation.des import LEADER_BEHAVIOURS, SupervisedDES, leader_des
from controllers.navigation.formation import (
    OPEN_MARGIN,
    REACH_MARGIN,
    TeamChannel,
    TeamConfig,
    Trail,
    slots_reachable,
    team_references,
)
from controllers.navigation.perception import (
    KIND_CONTACT,
    KIND_NONE,
    PerceptionConfig,
    perceive,
    segment_distance_to,
    sonar_hits,
    track_wall,
)
from controllers.navigation.planner import PlannerConfig, VoronoiPlanner, world_walls
from controllers.navigation.safety import EchoMemory, Governor, check_memory_steps
from formation_env.geometry import feasible_slots, segment_distance, slot_position
from formation_env.kinematics import scale_velocity, wrap_angle
from formation_env.robot import P3AT_SONARS

__all__ = ["LEADER_STATES", "DESLeader", "LeaderConfig", "make_des_leader"]

#: Per-world arrays of :class:`DESLeader` that one episode changes.
_EPISODE_STATE = (
    "behaviour", "targets", "final_pose", "has_final", "waypoints", "n_waypoints", "index",
    "plan_status", "home", "goal_xy", "need_plan", "time", "av_centre", "av_radius",
    "av_heading", "av_beta", "av_direction", "av_cluster", "wm_point", "wm_dir", "wm_side",
    "_patrol_goal",
)  # fmt: skip

#: The P3AT ring's sonar axes in the robot frame [rad].
_MOUNT_ANGLES = np.asarray(P3AT_SONARS)[:, 2]
#: A plan that leaves more than this off the leader's first heading is a sharp start:
#: its trail starts behind the way it will go [rad]; the way is taken to the first
#: waypoint farther than ``_START_REACH`` [m].
_SHARP_START = np.pi / 4
_START_REACH = 0.5

#: Leader DES states, in code order (:attr:`SupervisedDES.state` values index this).
LEADER_STATES = ("O1G1", "O1G2", "O2G1", "O2G2", "O3G1", "O3G2")
_CACHE = 16  # roadmaps and plans kept (least recently used dropped)
_HEADINGS = 24  # headings tried for the formation at the goal
_SETTLE_REACH = 0.4  # [m] from the goal, where the leader may settle
_TRAVEL_WEIGHT = 0.3  # [-] weight of the followers' way to their slots at the goal
_BOX_CHECKS = 40  # arrival poses, best first, checked for a boxed-in follower
_SETTLE_SPEED = 0.15  # [m/s] of that last move


@dataclass(frozen=True, kw_only=True)
class LeaderConfig:
    """Settings of the DES leader.

    Attributes:
        cruise: Cruise speed of the offset point [m/s].
        offset: Offset o of the controlled point [m].
        k_goal: Gain of goal navigation [1/s].
        switch_radius: Switch to the next waypoint within this distance (Sec. 5.2) [m].
        turning_radius: d_max = obstacle radius + this (Eq. 5.2) [m].
        block_margin: An obstacle blocks the way when the line to the waypoint passes
            within radius + robot radius + this of its centre [m].
        k_orbit: Gains (k1 = k2) of the obstacle virtual-leader law (Eq. 3.18) [1/s].
        beta_tol: β^d reached within this (return to goal navigation, Eq. 5.2) [rad].
        ambiguous: Half-width of the zone around β = ±π where the side is chosen by
            the robot's direction of travel (Sec. 5.2.1 hysteresis) [rad].
        d_wall: Distance held from a wall (Sec. 5.2.2) [m].
        wall_speed: Slide speed of the wall's virtual leader [m/s].
        wall_lookahead: A wall blocks the way when the line to the waypoint crosses it
            within this distance [m].
        wall_smoothing: Low-pass factor of the wall direction refitted each step while
            following it [-].
        stop_distance: The speed governor keeps the body this far from every echo in
            its way [m].
        echo_memory: Control steps of sonar echoes the governor remembers [-].
        formation_clearance: Plan to keep the formation's half-width plus this from
            walls where the map allows (formation-aware planning; False: the thesis's
            planner for the leader alone) [m].
        perception: Sonar event thresholds and the geometry source.
        planner: Voronoi planner settings.
        team: The team layer (references, pace).
    """

    cruise: float = 0.35  # [m/s]
    offset: float = 0.3  # [m]
    k_goal: float = 0.6  # [1/s]
    switch_radius: float = 0.5  # [m]
    turning_radius: float = 0.5  # [m]
    block_margin: float = 0.15  # [m]
    k_orbit: float = 0.9  # [1/s]
    beta_tol: float = 0.1  # [rad]
    ambiguous: float = 0.35  # [rad]
    d_wall: float = 0.7  # [m]
    wall_speed: float = 0.3  # [m/s]
    wall_lookahead: float = 1.2  # [m]
    wall_smoothing: float = 0.8  # [-]
    stop_distance: float = 0.05  # [m]
    echo_memory: int = 10  # [steps]
    formation_clearance: float | bool = 0.3  # [m]
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    team: TeamConfig = field(default_factory=TeamConfig)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "wall_smoothing":
                if not 0.0 <= value < 1.0:
                    raise ValueError(
                        f"LeaderConfig.wall_smoothing must be in [0, 1), got {value!r}"
                    )
            elif f.name == "formation_clearance":
                if value is not False and not (
                    isinstance(value, (int, float))
                    and not isinstance(value, bool)
                    and np.isfinite(value)
                    and value >= 0
                ):
                    raise ValueError(
                        "LeaderConfig.formation_clearance must be a distance >= 0 [m] or False, "
                        f"got {value!r}"
                    )
            elif isinstance(value, float) and not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"LeaderConfig.{f.name} must be finite and > 0, got {value!r}")
        check_memory_steps(self.echo_memory, "LeaderConfig.echo_memory")


class DESLeader:
    """Batched DES leader ``(obs (B, D), t (B,)) -> (v, ω)`` on its own observation rows.

    Args:
        context: The env's leader context: ``config`` (the FormationConfig: map, robot,
            sonar, dt), ``num_worlds`` and ``layout`` (the leader row's fields).
        config: Leader settings; defaults when omitted.

    Attributes:
        des: The supervised ``O ∥ G`` of every world (unit b = world b).
        channel: The team channel its followers join (:class:`TeamChannel`).
        behaviour: Behaviour code of the last step of every world (index into
            ``des.behaviour_names``).
    """

    #: The env hands this leader its observation row (not the true state).
    observes = True

    def __init__(self, context: Any, config: LeaderConfig | None = None) -> None:
        env_cfg = context.config
        self.config = cfg = LeaderConfig() if config is None else config
        self.env_config = env_cfg
        self.layout = dict(context.layout)
        self.B = B = int(context.num_worlds)
        self.dt = env_cfg.dt
        self.robot = env_cfg.robot
        self.world = env_cfg.world
        self.walls = world_walls(self.world)
        self.rooms = np.array(list(self.world.rooms.values()), float).reshape(-1, 4)
        slots = np.asarray(env_cfg.slots, float)
        self.slots = slots
        self.N = len(slots)
        self.goal_radius = env_cfg.goal_radius
        self.perception = dataclasses.replace(cfg.perception, max_range=env_cfg.sonar.max_range)
        sxy = slots[:, 0:1] * np.stack([np.cos(slots[:, 1]), np.sin(slots[:, 1])], -1)
        self.half_width = float(np.max(np.abs(sxy[:, 1]), initial=0.0))
        #: Reach of the slots abreast of the leader or ahead of it (rigid) [m].
        self.abreast = float(np.max(np.where(sxy[:, 0] >= 0.0, slots[:, 0], 0.0), initial=0.0))
        pref = 0.0
        if cfg.formation_clearance is not False:
            pref = self.half_width + self.robot.radius + float(cfg.formation_clearance)
        self.planner_config = dataclasses.replace(cfg.planner, preferred_clearance=pref)
        plant, sup = leader_des()
        self.des = SupervisedDES(plant, sup, LEADER_BEHAVIOURS, B)
        self.behaviour = np.zeros(B, dtype=np.int64)
        self.circles = np.zeros((B, self.world.n_circles, 3))
        self.channel = TeamChannel(B, slots)
        self.trail = Trail(B, spacing=cfg.team.trail_spacing)
        self.targets = np.zeros((B, self.N, 2))
        #: The pose each leader settles in at its goal, and whether it has one yet.
        self.final_pose = np.zeros((B, 3))
        self.has_final = np.zeros(B, dtype=bool)
        self.memory = EchoMemory(
            (B,), cfg.echo_memory, self.perception.max_range, env_cfg.sonar.min_range
        )
        self.governor = Governor(
            radius=self.robot.radius, a_max=self.robot.a_max, dt=self.dt, gap=cfg.stop_distance
        )
        W = 64
        self.waypoints = np.zeros((B, W, 2))
        self.n_waypoints = np.ones(B, dtype=np.int64)
        self.index = np.zeros(B, dtype=np.int64)
        self.plan_status = np.array(["none"] * B, dtype=object)
        self.home = np.zeros((B, 2))
        self.goal_xy = np.zeros((B, 2))
        self.need_plan = np.zeros(B, dtype=bool)
        self.time = np.zeros(B)
        # obstacle avoidance memory (Sec. 5.2.1)
        self.av_centre = np.zeros((B, 2))
        self.av_radius = np.zeros(B)
        self.av_heading = np.zeros(B)
        self.av_beta = np.zeros(B)
        self.av_direction = np.zeros(B)
        self.av_cluster = np.zeros(B, dtype=bool)
        # wall memory: the sliding virtual leader (Sec. 5.2.2)
        self.wm_point = np.zeros((B, 2))
        self.wm_dir = np.zeros((B, 2))
        self.wm_side = np.zeros(B)
        self._patrol_goal = np.zeros(B, dtype=bool)
        self._roadmaps: OrderedDict[bytes, VoronoiPlanner] = OrderedDict()
        self._plans: OrderedDict[bytes, tuple[NDArray, str]] = OrderedDict()
        # a world's episode state as built: reset restores it (nothing carries over)
        self._fresh = {name: getattr(self, name).copy() for name in _EPISODE_STATE}

    # ------------------------------------------------------------------ episode
    def reset(self, ids: NDArray, circles: NDArray | None = None) -> None:
        """Start new episodes in worlds ``ids``: their map (circles (k, K, 3)) and automata.

        The roadmap of each world's map is built (or found in the cache) now; the
        plan at the world's first step, from its measured position.

        Raises:
            ValueError: A map the planner cannot decompose (fewer than 2 bodies).
        """
        ids = np.asarray(ids, dtype=np.int64)
        if circles is not None:
            self.circles[ids] = np.asarray(circles, float).reshape(len(ids), -1, 3)
        for name, fresh in self._fresh.items():
            getattr(self, name)[ids] = fresh[ids]
        for b in ids:  # a map it cannot plan on fails here, not mid-episode
            self._roadmap(b)
        self.need_plan[ids] = True
        self.des.reset(np.isin(np.arange(self.B), ids))
        self.memory.reset(np.isin(np.arange(self.B), ids))
        self.channel.reset(ids)
        self.trail.reset(ids)

    def _roadmap(self, b: int) -> VoronoiPlanner:
        key = self.circles[b].round(6).tobytes()
        if key in self._roadmaps:
            self._roadmaps.move_to_end(key)
        else:
            self._roadmaps[key] = VoronoiPlanner(self.walls, self.circles[b], self.planner_config)
            if len(self._roadmaps) > _CACHE:
                self._roadmaps.popitem(last=False)
        return self._roadmaps[key]

    def _goal_of(self, b: int, start: NDArray) -> NDArray:
        """World b's goal: the map's, else the start mirrored through the arena's centre."""
        w = self.world
        if w.goal is not None:
            return np.asarray(w.goal, float)
        if w.bounds is None:
            nominal = start + 10.0 * np.array([np.cos(w.start[2]), np.sin(w.start[2])])
        else:
            x0, x1, y0, y1 = w.bounds
            nominal = np.array([x0 + x1, y0 + y1]) - np.asarray(w.start[:2], float)
        free = self._roadmap(b).free_point(nominal, self.planner_config.clearance + 0.1)
        return nominal if free is None else free

    def _plan(self, b: int, start: NDArray, goal: NDArray) -> None:
        """Plan world b (LRU-cached by its circles, start cell and goal)."""
        key = np.concatenate([self.circles[b].ravel().round(6), np.round(start / 0.25), goal])
        k = key.tobytes()
        if k in self._plans:
            self._plans.move_to_end(k)
        else:
            self._plans[k] = self._roadmap(b).route(start, goal)
            if len(self._plans) > _CACHE:
                self._plans.popitem(last=False)
        wps, status = self._plans[k]
        W = self.waypoints.shape[1]
        wps = wps[-W:]
        self.waypoints[b, : len(wps)] = wps
        self.waypoints[b, len(wps) :] = wps[-1]
        self.n_waypoints[b] = len(wps)
        self.index[b] = 0
        self.plan_status[b] = status
        self.goal_xy[b] = goal

    def _plan_pending(self, pose: NDArray, ranges: NDArray) -> None:
        first = np.flatnonzero(self.need_plan)
        for b in first:  # at episode start only
            start = pose[b, :2].copy()
            self.home[b] = start
            self._plan(int(b), start, self._goal_of(int(b), start))
        if len(first):
            self.trail.seed(first, *self._trail_start(pose[first], ranges[first], first))
        self.need_plan[:] = False

    def _trail_start(
        self, pose: NDArray, ranges: NDArray, worlds: NDArray
    ) -> tuple[NDArray, NDArray]:
        """Where a new episode's trail lies: straight back from the leader, short of
        what the sonars facing that way see; ``(poses (k, 3), lengths (k,))``.

        Straight back along its heading, unless its plan leaves more than
        ``_SHARP_START`` off that heading: then straight back along the way it will
        go, so that the rear slots are laid behind the team's way and not, once the
        leader has turned, ahead of it (beyond the thesis, whose leader starts along
        its path).
        """
        rows = np.arange(len(worlds))
        wps, n = self.waypoints[worlds], self.n_waypoints[worlds]
        far = np.linalg.norm(wps - pose[:, None, :2], axis=-1) > _START_REACH
        far &= np.arange(wps.shape[1])[None] < n[:, None]
        k = np.where(far.any(axis=1), np.argmax(far, axis=1), n - 1)
        d = wps[rows, k] - pose[:, :2]
        way = np.arctan2(d[:, 1], d[:, 0])
        # (a goal nearer than _START_REACH gives no way to go: never a sharp start)
        sharp = far.any(axis=1) & (np.abs(wrap_angle(way - pose[:, 2])) > _SHARP_START)
        start = pose.copy()
        start[:, 2] = np.where(sharp, way, pose[:, 2])
        # the two sonars nearest straight back of that heading, in the robot's frame
        back = wrap_angle(start[:, 2] + np.pi - pose[:, 2])
        off = np.abs(wrap_angle(_MOUNT_ANGLES[None] - back[:, None]))
        pair = np.argsort(off, axis=1, kind="stable")[:, :2]
        behind = np.take_along_axis(ranges, pair, axis=1).min(axis=1) - self.robot.radius
        return start, np.clip(behind, 0.0, 6.0)

    # ------------------------------------------------------------------ step
    def __call__(self, obs: NDArray, t: NDArray) -> tuple[NDArray, NDArray]:
        """Commands of every world's leader from its observation rows (B, D), shape (B,) each."""
        L = self.layout
        obs = np.asarray(obs, float)
        pose = obs[:, L["pose"]]
        ranges = obs[:, L["sonar"]]
        self._plan_pending(pose, ranges)
        self.time += self.dt
        self.trail.update(pose[:, :2])
        wp, goal = self._advance(pose)
        skip, moving = self._team_echoes(pose, ranges)
        events = self._events(pose, ranges, skip, wp, goal, moving[0])
        self._fire(events)
        v, w = self._behave(pose, wp, ranges)
        v, w = self._pace(pose, v, w)
        self.memory.update(pose, ranges, moving=skip)
        static_share = 1.0 if self.channel.heard.any() else None
        v = self.memory.govern(v, w, pose, self.governor, moving=moving, static_share=static_share)
        return v, w

    def _advance(self, pose: NDArray) -> tuple[NDArray, NDArray]:
        """Next waypoint within the switch radius (Sec. 5.2); returns (waypoint, goal)."""
        rows = np.arange(self.B)
        last = self.n_waypoints - 1
        for _ in range(self.waypoints.shape[1]):  # bounded by the waypoint count
            near = np.linalg.norm(self.waypoints[rows, self.index] - pose[:, :2], axis=1)
            step = (near < self.config.switch_radius) & (self.index < last)
            if not step.any():
                break
            self.index += step
        return self.waypoints[rows, self.index], self.waypoints[rows, last]

    def _team_echoes(self, pose: NDArray, ranges: NDArray) -> tuple[NDArray, tuple]:
        """Echoes on followers (broadcast positions): not planned around, not remembered.

        Returns the skip mask (B, 16) and the governor's moving echoes with each
        follower's speed along the leader's heading as its receding credit.
        """
        pts, valid = sonar_hits(pose, ranges, self.perception.max_range)
        ch = self.channel
        B = self.B
        credit = np.zeros((B, 16))
        if self.N == 0 or not ch.heard.any():
            return np.zeros((B, 16), bool), (
                pts,
                np.zeros((B, 16)),
                np.zeros((B, 16), bool),
                credit,
            )
        fp = ch.pose[:, :, :2]  # (B, N, 2)
        d = np.linalg.norm(pts[:, :, None] - fp[:, None], axis=-1)  # (B, 16, N)
        d = np.where(ch.heard[:, None], d, np.inf)
        near = np.argmin(d, axis=-1)
        skip = valid & (np.min(d, axis=-1) < self.robot.radius + 0.3)
        heading = np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
        fv = ch.vel[..., 0:1] * np.stack([np.cos(ch.pose[..., 2]), np.sin(ch.pose[..., 2])], -1)
        along = np.sum(fv * heading[:, None], -1)  # (B, N)
        credit = np.take_along_axis(along, near, axis=1)
        unc = np.zeros((B, 16))
        return skip, (pts, unc, skip, credit)

    def _events(
        self, pose: NDArray, ranges: NDArray, skip: NDArray, wp: NDArray, goal: NDArray,
        hits: NDArray,
    ) -> list[tuple[str, NDArray]]:  # fmt: skip
        """Sensed events of every world (``hits``: the sonars' echo points, (B, 16, 2)),
        in firing order; updates the behaviour memories."""
        cfg, pc, r = self.config, self.perception, self.robot.radius
        o_state, g_state = divmod(self.des.state, 2)  # LEADER_STATES: O1G1, O1G2, O2G1, ...
        in_o2, in_o3, in_g1 = o_state == 1, o_state == 2, g_state == 0
        at_goal = np.linalg.norm(goal - pose[:, :2], axis=1) < self.goal_radius
        alpha1 = ~in_g1 & at_goal
        alpha2 = in_g1 & ~at_goal
        B = self.B
        ob, kind, wall, side = perceive(
            pose, ranges, skip,
            pc.obstacle_range + pc.release_margin * in_o3,
            np.full(B, pc.ahead_angle),
            np.ones(B),
            pc.wall_range + pc.release_margin * in_o2,
            pc, np.arange(B), self.circles, self.walls, r, hits,
        )  # fmt: skip
        seen = kind != KIND_NONE
        centre, radius = ob[:, :2], ob[:, 2]
        reach = radius + r + cfg.block_margin
        blocking = seen & (segment_distance_to(centre, pose[:, :2], wp) < reach)
        ctrl = pose[:, :2] + cfg.offset * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
        beta1 = np.zeros(B, bool)
        beta2 = np.zeros(B, bool)
        beta3 = np.zeros(B, bool)
        # --- avoiding (O3): refine, hand over to a cluster's next obstacle, or leave
        same = in_o3 & seen & (np.linalg.norm(centre - self.av_centre, axis=1) < 0.6)
        self.av_centre[same] = 0.8 * self.av_centre[same] + 0.2 * centre[same]
        grow = same & (kind != KIND_CONTACT)
        self.av_radius[grow] = np.maximum(self.av_radius[grow], radius[grow])
        hand = in_o3 & ~same & blocking & (kind != KIND_CONTACT) & ~self.av_cluster
        if hand.any():  # a second obstacle of a cluster (Eq. 5.3-5.4): round it to P2
            theta_h, beta_d = cluster_target(self.av_centre[hand], centre[hand], wp[hand])
            now = bearing_from(self.av_centre[hand], self.av_heading[hand], ctrl[hand])
            travel = np.where(wrap_angle(self.av_beta[hand] - now) >= 0, 1.0, -1.0)
            self.av_centre[hand], self.av_radius[hand] = centre[hand], radius[hand]
            self.av_heading[hand], self.av_beta[hand] = theta_h, beta_d
            self.av_direction[hand], self.av_cluster[hand] = travel, True
        av_block = segment_distance_to(self.av_centre, pose[:, :2], wp) < (
            self.av_radius + r + cfg.block_margin
        )
        clear = ~seen | ~av_block
        alpha, _, beta_abs = single_obstacle_target(
            self.av_centre, self.av_radius, wp, cfg.turning_radius
        )
        now = bearing_from(self.av_centre, self.av_heading, ctrl)
        at_p2 = (
            in_o3
            & self.av_cluster
            & ((np.abs(wrap_angle(self.av_beta - now)) < cfg.beta_tol) | clear)
        )
        if at_p2.any():  # at P2: back to Eq. 5.1-5.2 around the cluster's last obstacle
            side_ = np.where(np.abs(now) > np.pi / 2, -self.av_direction, self.av_direction)
            self.av_heading[at_p2] = alpha[at_p2]
            self.av_beta[at_p2] = np.where(side_ >= 0, 1.0, -1.0)[at_p2] * beta_abs[at_p2]
            self.av_direction[at_p2], self.av_cluster[at_p2] = 0.0, False
        single = in_o3 & ~self.av_cluster & ~at_p2
        self.av_heading[single] = alpha[single]
        sign = np.where(self.av_beta >= 0, 1.0, -1.0)
        self.av_beta[single] = (sign * beta_abs)[single]
        now = bearing_from(self.av_centre, self.av_heading, ctrl)
        done = ~self.av_cluster & (np.abs(wrap_angle(self.av_beta - now)) < cfg.beta_tol)
        beta3 |= in_o3 & (done | ~av_block)
        # --- exploring or wall following: a blocking obstacle starts an avoidance
        start = ~in_o3 & blocking
        if start.any():
            self._start_avoid(start, centre, radius, pose, wp, ctrl)
        beta1 |= start
        # --- walls
        have_wall = side != 0
        wpt, wdir = wall[:, :2], wall[:, 2:4]
        blocked = have_wall & self._wall_blocks(wpt, wdir, pose, wp)
        rest = ~in_o3 & ~start
        in_o1 = ~in_o2 & ~in_o3
        begin = rest & in_o1 & blocked
        if begin.any():
            d = np.where((np.sum((wp - pose[:, :2]) * wdir, -1) >= 0)[:, None], wdir, -wdir)
            self.wm_point[begin], self.wm_dir[begin] = wpt[begin], d[begin]
            self.wm_side[begin] = side[begin]
        beta2 |= begin
        beta3 |= rest & in_o2 & ~blocked
        track = rest & in_o2 & blocked
        if track.any():
            p, d = track_wall(
                self.wm_point[track], self.wm_dir[track], wpt[track], wdir[track],
                cfg.wall_smoothing,
            )  # fmt: skip
            self.wm_point[track], self.wm_dir[track] = p, d
        events = [("alpha1", alpha1), ("alpha2", alpha2), ("beta1", beta1), ("beta2", beta2),
                  ("beta3", beta3)]  # fmt: skip
        self._patrol_goal = alpha1 & (self.world.goal is None)
        return events

    def _start_avoid(
        self, m: NDArray, centre: NDArray, radius: NDArray, pose: NDArray, wp: NDArray,
        ctrl: NDArray,
    ) -> None:  # fmt: skip
        """Begin avoiding the obstacle seen in worlds ``m`` (Eq. 5.1-5.2, side with hysteresis)."""
        cfg = self.config
        alpha, _, beta_abs = single_obstacle_target(centre[m], radius[m], wp[m], cfg.turning_radius)
        beta = bearing_from(centre[m], alpha, pose[m, :2])
        rel = pose[m, :2] - centre[m]
        ccw = rel[:, 0] * np.sin(pose[m, 2]) - rel[:, 1] * np.cos(pose[m, 2]) > 0.0
        side = np.where(
            np.abs(beta) > np.pi - cfg.ambiguous,  # near ±π: the side the robot moves to
            np.where(ccw, -1.0, 1.0),
            np.where(beta >= 0, 1.0, -1.0),
        )
        self.av_centre[m], self.av_radius[m] = centre[m], radius[m]
        self.av_heading[m], self.av_beta[m] = alpha, side * beta_abs
        self.av_direction[m], self.av_cluster[m] = 0.0, False

    def _wall_blocks(
        self, point: NDArray, direction: NDArray, pose: NDArray, wp: NDArray
    ) -> NDArray:
        """The way to the waypoint crosses the wall line within the look-ahead."""
        n = np.stack([-direction[:, 1], direction[:, 0]], -1)
        s0 = np.sum((pose[:, :2] - point) * n, -1)
        s1 = np.sum((wp - point) * n, -1)
        heading = np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
        facing = np.abs(np.sum(heading * direction, -1)) < 0.5  # an obstacle's business
        u = s0 / (s0 - s1 + 1e-12)
        near = u * np.linalg.norm(wp - pose[:, :2], axis=1) < self.config.wall_lookahead
        return (s0 * s1 <= 0) & ~facing & near

    def _fire(self, events: list[tuple[str, NDArray]]) -> None:
        des = self.des
        for name, where in events:
            des.fire(name, where, self.time)
        if self._patrol_goal.any():  # patrol a goal-less map: the next goal is where it started
            for b in np.flatnonzero(self._patrol_goal & (des.state % 2 == 0)):  # back in G1
                nxt = self.home[b].copy()
                self.home[b] = self.goal_xy[b].copy()
                self._plan(int(b), self.waypoints[b, self.index[b]].copy(), nxt)
        for name in ("alpha3", "beta4", "beta5"):  # the moves the supervisor enables
            des.fire(name, True, self.time)
        self.behaviour = des.behaviour_code()

    def _behave(self, pose: NDArray, wp: NDArray, ranges: NDArray) -> tuple[NDArray, NDArray]:
        """The law of every world's behaviour (each computed for all worlds, then selected)."""
        cfg, o = self.config, self.config.offset
        names = self.des.behaviour_names
        beh = self.behaviour
        v = np.zeros(self.B)
        w = np.zeros(self.B)
        nav = beh == names.index("goal_navigation")
        if nav.any():
            vn, wn = point_control(pose[nav], wp[nav], np.zeros(2), cfg.k_goal, o, cfg.cruise)
            v[nav], w[nav] = vn, wn
        av = beh == names.index("goal_obstacle_avoidance")
        if av.any():
            vo, wo, _ = orbit_command(
                pose[av], self.av_centre[av], self.av_heading[av],
                self.av_radius[av] + cfg.turning_radius, self.av_beta[av], self.av_direction[av],
                k1=cfg.k_orbit, k2=cfg.k_orbit, o=o, v_cap=cfg.cruise,
            )  # fmt: skip
            v[av], w[av] = vo, wo
        wf = beh == names.index("wall_following")
        if wf.any():
            # the virtual leader slides along the wall, kept level with the robot
            along = np.sum((pose[wf, :2] - self.wm_point[wf]) * self.wm_dir[wf], -1)
            lead = np.clip(along + 0.3, -0.2, 0.6)
            self.wm_point[wf] += (
                np.minimum(cfg.wall_speed * self.dt, np.maximum(lead, 0.0))[:, None]
                * self.wm_dir[wf]
            )
            target = wall_target(self.wm_point[wf], self.wm_dir[wf], self.wm_side[wf], cfg.d_wall)
            vw, ww = point_control(
                pose[wf], target, cfg.wall_speed * self.wm_dir[wf], cfg.k_goal, o, cfg.cruise
            )
            v[wf], w[wf] = vw, ww
        st = (beh == names.index("stationary")) & self.has_final
        if st.any():  # at the goal: to the pose the formation fits best, slowly
            target = self.final_pose[st]
            rel = target[:, :2] - pose[st, :2]
            dist = np.linalg.norm(rel, axis=1)
            toward = rel / np.maximum(dist, 1e-9)[:, None]
            # the offset point aims o past the target, so that the centre gets there
            vs, ws = point_control(pose[st], target[:, :2] + o * toward, np.zeros(2),
                                   cfg.k_goal, o, _SETTLE_SPEED)  # fmt: skip
            turn = wrap_angle(target[:, 2] - pose[st, 2])
            there = dist < 0.08
            v[st] = np.where(there, 0.0, vs)
            w[st] = np.where(there, np.clip(2.0 * cfg.k_goal * turn, -0.5, 0.5)
                             * (np.abs(turn) > 0.05), ws)  # fmt: skip
        ra = beh == names.index("reactive_avoidance")
        if ra.any():
            front = ranges[ra, 2:6].min(axis=1)
            left, right = ranges[ra, 0:3].min(axis=1), ranges[ra, 5:8].min(axis=1)
            v[ra] = 0.1 * (front > 0.6)
            w[ra] = 0.5 * np.where(left > right, 1.0, -1.0)
        return v, w

    def _pace(self, pose: NDArray, v: NDArray, w: NDArray) -> tuple[NDArray, NDArray]:
        """Send the followers their references; keep a pace the formation can follow."""
        team = self.config.team
        rob = self.robot
        v, w = scale_velocity(v, w, rob.v_max, rob.w_max)
        if self.N == 0 or not self.channel.heard.any():
            return v, w  # no follower expert on the channel: it navigates alone
        stopped = np.linalg.norm(self.goal_xy - pose[:, :2], axis=1) < self.goal_radius
        stopped &= self.world.goal is not None
        new = stopped & ~self.has_final
        if new.any():
            self.final_pose[new] = self._arrival_pose(pose[new], np.flatnonzero(new))
            self.has_final[new] = True
        settle = np.where(self.has_final[:, None], self.final_pose, pose)
        # the waypoints still ahead of each leader, the current one first
        W = self.waypoints.shape[1]
        take = np.minimum(self.index[:, None] + np.arange(W)[None], W - 1)
        ahead = np.take_along_axis(self.waypoints, take[..., None], axis=1)
        self.targets = team_references(
            pose, self.slots, self.channel, self.trail, (ahead, self.n_waypoints - self.index),
            self.walls, self.circles, self.rooms, self.world.doors, rob.radius, team, self.dt,
            stopped, settle,
        )  # fmt: skip
        # followers abreast (or ahead) move rigidly with the leader, at up to |v| + |ω| w;
        # those behind follow its trail, at about its speed
        lam = np.maximum(1.0, (np.abs(v) + np.abs(w) * self.abreast) / team.team_speed)
        lag = np.max(np.where(self.channel.heard, self.channel.lag, 0.0), axis=1)
        pace = np.clip(
            1.0 - (1.0 - team.min_pace) * (lag - team.lag_slow) / (team.lag_stop - team.lag_slow),
            team.min_pace,
            1.0,
        )
        # at the goal the references are laid from the settle pose, not from the
        # leader: it settles at its own pace (its slow turn swept the slots round)
        pace = np.where(stopped, 1.0, pace)
        return v * pace / lam, w * pace / lam

    def _arrival_pose(self, pose: NDArray, worlds: NDArray) -> NDArray:
        """The pose near the goal whose slots fit the map best (formation-aware arrival).

        Candidates: positions within ``_SETTLE_REACH`` of the goal on a 0.2 m grid
        (where the leader's body fits) × ``_HEADINGS`` headings. The best has the
        least total displacement of its feasible slots from the nominal ones (an
        infeasible slot counts 10 m), plus ``_TRAVEL_WEIGHT`` × the followers' straight
        way to their slots (a formation laid on the far side of the leader makes the
        team file past it, and the first to settle box in the last), plus half the way
        from where the leader stopped. This goes beyond the thesis, whose leader stops
        as it arrives: behind a leader that arrives through a door, the rear slots lie
        in the doorway or the next room, and the feasible slots they move to crowd
        round the door, where the followers that settle first wall off those that come
        last.

        Returns:
            ``(x, y, θ)`` of each world, shape (k, 3).
        """
        k = len(worlds)
        grid = np.arange(-_SETTLE_REACH, _SETTLE_REACH + 1e-9, 0.2)
        off = np.stack(np.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2)
        off = off[np.linalg.norm(off, axis=1) <= _SETTLE_REACH + 1e-9]
        heads = np.linspace(0.0, 2 * np.pi, _HEADINGS, endpoint=False)
        P, H = len(off), len(heads)
        goal = self.goal_xy[worlds]
        cand = np.empty((k, P, H, 3))
        cand[..., :2] = (goal[:, None] + off[None])[:, :, None]
        cand[..., 2] = heads
        flat = cand.reshape(-1, 3)
        circles = np.repeat(self.circles[worlds], P * H, axis=0)
        nominal = slot_position(flat[:, None], self.slots[None])
        feasible, found = feasible_slots(
            np.broadcast_to(flat[:, None, :2], nominal.shape), nominal, self.walls, circles,
            None, self.robot.radius, rooms=self.rooms, doors=self.world.doors,
        )  # fmt: skip
        moved = np.where(found, np.linalg.norm(feasible - nominal, axis=-1), 10.0).sum(-1)
        # the leader's own body must fit there
        gap = segment_distance(flat[:, :2], self.walls).min(axis=-1)
        gap = np.minimum(gap, np.min(
            np.linalg.norm(flat[:, None, :2] - circles[..., :2], axis=-1) - circles[..., 2],
            axis=-1, initial=np.inf,
        ))  # fmt: skip
        score = moved + 10.0 * (gap < self.robot.radius + 0.1)
        # the way its followers have to go there (straight, from where they are heard)
        ch = self.channel
        team = np.repeat(ch.pose[worlds, :, :2], P * H, axis=0)
        heard = np.repeat(ch.heard[worlds], P * H, axis=0)
        travel = np.where(heard, np.linalg.norm(feasible - team, axis=-1), 0.0).sum(-1)
        score = score + _TRAVEL_WEIGHT * travel
        score = score + 0.5 * np.linalg.norm(flat[:, :2] - np.repeat(pose[:, :2], P * H, 0), axis=1)
        # the best that boxes no follower in: each can still reach its slot round the
        # leader and every other follower standing at its own (whoever settles first)
        score = score.reshape(k, P * H)
        cand = cand.reshape(k, P * H, 3)
        feasible = feasible.reshape(k, P * H, -1, 2)
        best = np.argmin(score, axis=1)
        for q, b in enumerate(worlds):  # once per arrival, not every step
            best[q] = self._first_unboxed(b, cand[q], feasible[q], score[q], best[q])
        return cand[np.arange(k), best]

    def _first_unboxed(
        self, b: int, cand: NDArray, slots: NDArray, score: NDArray, fallback: int
    ) -> int:
        """The best-scored of the ``_BOX_CHECKS`` best candidate poses (cand (C, 3),
        their slots (C, N, 2)) of world b that boxes no follower in: whose ways are
        comfortably open (:data:`.formation.REACH_MARGIN`), else open at all
        (:data:`.formation.OPEN_MARGIN`), else ``fallback``."""
        ch = self.channel
        order = np.argsort(score, kind="stable")[:_BOX_CHECKS]
        for margin in (REACH_MARGIN, OPEN_MARGIN):
            for c in order:
                if slots_reachable(
                    ch.pose[b, :, :2], ch.heard[b], ch.rank[b], cand[c, :2], slots[c],
                    self.walls, self.circles[b], self.robot.radius, margin,
                ):  # fmt: skip
                    return int(c)
        return fallback

    # ------------------------------------------------------------------ views
    def waypoints_of(self, b: int = 0) -> NDArray:
        """The planned waypoints of world b, shape (W, 2) [m]."""
        return self.waypoints[b, : self.n_waypoints[b]].copy()

    def state_names(self) -> NDArray:
        """Each world's leader state name."""
        return self.des.names()


def make_des_leader(context: Any) -> DESLeader:
    """Leader-registry factory of ``FormationConfig(leader="des")``."""
    return DESLeader(context)
