"""The DES leader (thesis Sec. 5.2, 5.4.1): plan, navigate, avoid obstacles, follow walls.

``FormationConfig(leader="des")`` builds it through the leader-plugin hook
(:func:`make_des_leader`). At each episode start (``reset(ids)``) it plans Voronoi/A*
waypoints for every world from its start to the map's goal around that world's
circles (the ``obstacles`` map draws new ones per episode; a map without a goal gets
the point opposite the start across the arena's centre). Each step it

1. senses with the leader's sonars (:mod:`controllers.navigation.perception`),
2. turns the readings into DES events (β1 obstacle blocking the way to the waypoint,
   β2 a wall blocking it, β3 free, α1 goal reached, α2 goal computed),
3. lets the supervised ``O ∥ G`` automaton (Table 5.1) take them, and
4. runs the behaviour bound to the new state: goal navigation (Eq. 2.8–2.9), goal
   navigation with obstacle avoidance (Eq. 5.1–5.2, clustered obstacles Eq. 5.3–5.4),
   wall following with the sliding virtual leader (Sec. 5.2.2), reactive avoidance, stop.

The transition log (:attr:`DESLeader.des`) draws Fig. 5.12 (a) and counts chattering.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.des import LEADER_BEHAVIOURS, SupervisedDES, leader_des
from controllers.navigation.behaviours import (
    bearing_from,
    cluster_target,
    orbit_command,
    point_control,
    single_obstacle_target,
    wall_target,
)
from controllers.navigation.perception import (
    Obstacle,
    PerceptionConfig,
    perceive_obstacle,
    perceive_wall,
    sonar_hits,
    track_wall,
)
from controllers.navigation.safety import EchoMemory, govern_speed
from controllers.planner import PlannerConfig, clearance, plan_path, world_walls

__all__ = ["DESLeader", "LeaderConfig", "make_des_leader"]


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
        wall_smoothing: Low-pass factor of the wall direction refitted each step while
            following it [-].
        wall_lookahead: A wall blocks the way when the line to the waypoint crosses it
            within this distance [m].
        robot_radius: Robot collision radius [m].
        stop_distance: The speed governor (:mod:`controllers.navigation.safety`) keeps
            the body this far from every echo in its way [m].
        echo_memory: Control steps of sonar echoes the governor remembers [-].
        ignore_followers: The followers broadcast their positions: an obstacle percept
            on one of them is not planned around (the speed governor still yields to
            it, and keeping clear of the leader is the follower's job).
        perception: Sonar event thresholds and the geometry source.
        planner: Voronoi planner settings.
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
    robot_radius: float = 0.3  # [m]
    stop_distance: float = 0.05  # [m]
    echo_memory: int = 10  # [steps]
    ignore_followers: bool = True
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "wall_smoothing":
                if not 0.0 <= value < 1.0:
                    raise ValueError(
                        f"LeaderConfig.wall_smoothing must be in [0, 1), got {value!r}"
                    )
            elif isinstance(value, float) and not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"LeaderConfig.{f.name} must be finite and > 0, got {value!r}")
        if not isinstance(self.echo_memory, int) or self.echo_memory < 1:
            raise ValueError(
                f"LeaderConfig.echo_memory must be an int >= 1, got {self.echo_memory!r}"
            )


@dataclass
class _Avoid:
    """Memory of one obstacle-avoidance episode."""

    centre: NDArray
    radius: float
    heading: float
    beta_d: float
    direction: int
    cluster: bool = False


@dataclass
class _WallMem:
    """Memory of one wall-following episode: the sliding virtual leader."""

    point: NDArray
    direction: NDArray
    side: int


def _segment_distance(c: NDArray, a: NDArray, b: NDArray) -> float:
    e = b - a
    u = float(np.clip((c - a) @ e / max(e @ e, 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + u * e - c))


class DESLeader:
    """Batched DES leader policy ``(state (B, 5), t (B,)) -> (v, ω)`` for the simulator.

    Args:
        sim: The :class:`~formation_env.sim.Simulator` (map, circles, the leader's sonars).
        config: Leader settings; defaults when omitted.

    Attributes:
        des: The supervised ``O ∥ G`` of every world (unit b = world b), with its log.
        waypoints: Planned waypoints of every world, each shape (W, 2) [m].
        behaviour_trace: Behaviour of the last step of every world.
    """

    def __init__(self, sim: Any, config: LeaderConfig | None = None) -> None:
        self.sim = sim
        self.config = cfg = LeaderConfig() if config is None else config
        if cfg.robot_radius != sim.config.robot.radius:
            self.config = cfg = dataclasses.replace(cfg, robot_radius=sim.config.robot.radius)
        self.B = sim.B
        self.dt = sim.config.dt
        plant, sup = leader_des()
        self.des = SupervisedDES(plant, sup, LEADER_BEHAVIOURS, self.B)
        self.walls = world_walls(sim.world)
        self.waypoints: list[NDArray] = [np.zeros((1, 2))] * self.B
        self.index = np.zeros(self.B, dtype=np.int64)
        self.avoid: list[_Avoid | None] = [None] * self.B
        self.wall: list[_WallMem | None] = [None] * self.B
        self.behaviour_trace = ["stationary"] * self.B
        self.goal_radius = sim.config.goal_radius
        self._plans: dict[tuple[bytes, bytes], NDArray] = {}
        self.home = np.zeros((self.B, 2))
        self.memory = EchoMemory(
            (self.B,), cfg.echo_memory, cfg.perception.max_range, sim.config.sonar.min_range
        )

    # ------------------------------------------------------------------ episode
    def goal(self, b: int = 0) -> NDArray:
        """World b's goal: the map's, else the start mirrored through the arena's centre.

        Without a map goal the leader patrols: on reaching the goal it plans back to
        its start (α1 then α2 of the G automaton). A mirrored point inside an obstacle
        moves to the nearest free point of rings around it.
        """
        w = self.sim.world
        if w.goal is not None:
            return np.asarray(w.goal, float)
        start = np.asarray(w.start[:2], float)
        if w.bounds is None:
            nominal = start + 10.0 * np.array([np.cos(w.start[2]), np.sin(w.start[2])])
        else:
            x0, x1, y0, y1 = w.bounds
            nominal = np.array([x0 + x1, y0 + y1]) - start
        walls, circ, need = self.walls, self.sim.circles[b], self.config.planner.clearance + 0.1
        for ring in np.arange(0.0, 5.0, 0.25):  # nearest free point, 20 rings at most
            ang = np.linspace(0, 2 * np.pi, max(1, int(8 * ring / 0.25)), endpoint=False)
            cand = nominal + ring * np.stack([np.cos(ang), np.sin(ang)], -1)
            ok = clearance(cand, walls, circ) >= need
            if ok.any():
                return cand[np.flatnonzero(ok)[0]]
        raise ValueError(f"map {w.name!r}: no free goal near {nominal.tolist()}")

    def _plan(self, b: int, start: NDArray, goal: NDArray) -> NDArray:
        """Plan world b (cached by its circles, start and goal: the office's are fixed)."""
        circles = self.sim.circles[b]
        key = (circles.round(6).tobytes(), np.concatenate([start, goal]).round(3).tobytes())
        if key not in self._plans:
            self._plans[key] = plan_path(
                self.sim.world, start, goal, circles=circles, config=self.config.planner
            )
        return self._plans[key]

    def reset(self, ids: NDArray) -> None:
        """Plan each world's waypoints (its own circles) and reset its automaton.

        Raises:
            ValueError: no path exists in a world (from the planner).
        """
        for b in np.asarray(ids, dtype=np.int64):  # at episode start only
            goal = self.goal(int(b))
            self.home[b] = self.sim.pose[b, 0, :2].copy()
            self.waypoints[b] = self._plan(int(b), self.sim.pose[b, 0, :2], goal)
            self.index[b] = 0
            self.avoid[b] = None
            self.wall[b] = None
            self.des.reset([int(b)])
            self.memory.reset(int(b))
            self.behaviour_trace[b] = "stationary"

    # ------------------------------------------------------------------ step
    def __call__(self, state: NDArray, t: NDArray) -> tuple[NDArray, NDArray]:
        """Commands of every world's leader, shape (B,) each [m/s, rad/s]."""
        v = np.zeros(self.B)
        w = np.zeros(self.B)
        pts, valid = sonar_hits(
            state[:, :3], self.sim.sonar[:, 0], self.config.perception.max_range
        )
        for b in range(self.B):  # per-world DES logic (a few dict look-ups and 2-vectors)
            v[b], w[b] = self._step(b, state[b], pts[b], valid[b], self.sim.sonar[b, 0])
        rob = self.sim.config.robot
        self.memory.update(state[:, :3], self.sim.sonar[:, 0])
        v = govern_speed(
            v,
            w,
            self.memory.local(state[:, :3]),
            radius=rob.radius,
            a_max=rob.a_max,
            dt=self.dt,
            gap=self.config.stop_distance,
        )
        return v, w

    def _blocking(self, ob: Obstacle, pose: NDArray, wp: NDArray) -> bool:
        cfg = self.config
        reach = ob.radius + cfg.robot_radius + cfg.block_margin
        return _segment_distance(ob.centre, pose[:2], wp) < reach

    def _start_avoid(self, b: int, ob: Obstacle, pose: NDArray, wp: NDArray) -> _Avoid:
        cfg = self.config
        alpha, _, beta_abs = single_obstacle_target(ob.centre, ob.radius, wp, cfg.turning_radius)
        beta = float(bearing_from(ob.centre, alpha, pose[:2]))
        if abs(beta) > np.pi - cfg.ambiguous:  # near ±π: the side the robot already moves to
            r = pose[:2] - ob.centre
            ccw = r[0] * np.sin(pose[2]) - r[1] * np.cos(pose[2]) > 0.0
            side = -1 if ccw else 1
        else:
            side = 1 if beta >= 0 else -1
        return _Avoid(ob.centre.copy(), ob.radius, float(alpha), side * float(beta_abs), 0)

    def _step(
        self, b: int, st: NDArray, pts: NDArray, valid: NDArray, ranges: NDArray
    ) -> tuple[float, float]:
        cfg, pc = self.config, self.config.perception
        pose = st[:3]
        now = float(self.sim.step_count[b]) * self.dt
        wps = self.waypoints[b]
        while (
            self.index[b] < len(wps) - 1
            and np.linalg.norm(wps[self.index[b]] - pose[:2]) < cfg.switch_radius
        ):
            self.index[b] += 1  # Sec. 5.2: next sub-goal within the turning radius
        wp = wps[self.index[b]]
        goal = wps[-1]
        q = self.des.state[b]
        events: list[str] = []
        if q.endswith("G2") and np.linalg.norm(goal - pose[:2]) < self.goal_radius:
            events.append("alpha1")
        elif q.endswith("G1") and np.linalg.norm(goal - pose[:2]) >= self.goal_radius:
            events.append("alpha2")
        circ, segs = self.sim.circles[b], self.walls
        hold = q.startswith("O3")
        thr = pc.obstacle_range + (pc.release_margin if hold else 0.0)
        ob = perceive_obstacle(
            pose,
            pts,
            valid,
            ranges,
            pc,
            thr,
            segments=segs,
            circles=circ,
            robot_radius=cfg.robot_radius,
        )
        if ob is not None and cfg.ignore_followers and self.sim.R > 1:
            near = np.linalg.norm(self.sim.pose[b, 1:, :2] - ob.centre, axis=-1)
            if near.min() < ob.radius + 2.0 * cfg.robot_radius:
                ob = None  # a follower's echo
        av = self.avoid[b]
        if q.startswith("O3") and av is not None:
            if ob is not None and np.linalg.norm(ob.centre - av.centre) < 0.6:
                av.centre = 0.8 * av.centre + 0.2 * ob.centre  # refine the estimate
                av.radius = max(av.radius, ob.radius) if ob.kind != "contact" else av.radius
            elif (
                ob is not None
                and self._blocking(ob, pose, wp)
                and ob.kind != "contact"
                and not av.cluster
            ):
                # a second obstacle of a cluster (Eq. 5.3-5.4): go round it to P2, same way
                theta_h, beta_d = cluster_target(av.centre, ob.centre, wp)
                beta_now = float(bearing_from(av.centre, av.heading, self._controlled_point(pose)))
                travel = 1 if wrap(av.beta_d - beta_now) >= 0 else -1
                self.avoid[b] = av = _Avoid(
                    ob.centre.copy(), ob.radius, float(theta_h), float(beta_d), travel, cluster=True
                )
            clear = ob is None or not self._blocking(
                Obstacle(av.centre, av.radius, "circle"), pose, wp
            )
            alpha, _, beta_abs = single_obstacle_target(
                av.centre, av.radius, wp, cfg.turning_radius
            )
            if av.cluster:
                beta_now = float(bearing_from(av.centre, av.heading, self._controlled_point(pose)))
                if abs(wrap(av.beta_d - beta_now)) < cfg.beta_tol or clear:  # at P2: Eq. 5.1-5.2
                    side = -av.direction if abs(beta_now) > np.pi / 2 else av.direction
                    self.avoid[b] = av = _Avoid(
                        av.centre, av.radius, float(alpha), float(np.sign(side) * beta_abs), 0
                    )
            else:
                av.heading = float(alpha)
                av.beta_d = float(np.sign(av.beta_d or 1.0) * beta_abs)
            beta_now = float(bearing_from(av.centre, av.heading, self._controlled_point(pose)))
            done = (not av.cluster) and (abs(wrap(av.beta_d - beta_now)) < cfg.beta_tol)
            if done or not self._blocking(Obstacle(av.centre, av.radius, "circle"), pose, wp):
                events.append("beta3")
        elif ob is not None and self._blocking(ob, pose, wp):
            events.append("beta1")
            self.avoid[b] = self._start_avoid(b, ob, pose, wp)
        else:
            wall = perceive_wall(
                pose,
                pts,
                valid,
                ranges,
                pc,
                pc.wall_range + (pc.release_margin if q.startswith("O2") else 0.0),
                segments=segs,
            )
            blocked = wall is not None and self._wall_blocks(wall, pose, wp)
            if q.startswith("O1") and blocked:
                assert wall is not None
                events.append("beta2")
                self.wall[b] = _WallMem(
                    wall.point.copy(), self._wall_heading(wall, pose, wp), wall.side
                )
            elif q.startswith("O2") and not blocked:
                events.append("beta3")
            elif q.startswith("O2") and wall is not None and self.wall[b] is not None:
                wm = self.wall[b]
                wm.point, wm.direction = track_wall(
                    wm.point, wm.direction, wall, cfg.wall_smoothing
                )
        for e in events:
            self.des.fire(b, e, now)
        if "alpha1" in events and self.sim.world.goal is None and self.des.state[b].endswith("G1"):
            # patrol a goal-less map: the next goal is where this leg started
            nxt = self.home[b].copy()
            self.home[b] = goal.copy()
            self.waypoints[b] = self._plan(b, pose[:2].copy(), nxt)
            self.index[b] = 0
        for e in ("alpha3", "beta4", "beta5"):  # the moves the supervisor enables
            self.des.fire(b, e, now)
        beh = self.des.behaviour(b)
        self.behaviour_trace[b] = beh
        return self._behave(b, beh, pose, wp, pts, valid, ranges)

    def _controlled_point(self, pose: NDArray) -> NDArray:
        """The offset point the behaviours steer (the orbit law holds its β, not the centre's)."""
        o = self.config.offset
        return pose[:2] + o * np.array([np.cos(pose[2]), np.sin(pose[2])])

    def _wall_blocks(self, wall: Any, pose: NDArray, wp: NDArray) -> bool:
        """The way to the waypoint crosses the wall line within the look-ahead."""
        n = np.array([-wall.direction[1], wall.direction[0]])
        s0, s1 = (pose[:2] - wall.point) @ n, (wp - wall.point) @ n
        if s0 * s1 > 0:
            return False
        heading = np.array([np.cos(pose[2]), np.sin(pose[2])])
        if abs(heading @ wall.direction) < 0.5:  # facing the wall: an obstacle's business
            return False
        u = s0 / (s0 - s1 + 1e-12)
        return float(u * np.linalg.norm(wp - pose[:2])) < self.config.wall_lookahead

    def _wall_heading(self, wall: Any, pose: NDArray, wp: NDArray) -> NDArray:
        d = wall.direction
        return d if (wp - pose[:2]) @ d >= 0 else -d

    def _behave(
        self,
        b: int,
        beh: str,
        pose: NDArray,
        wp: NDArray,
        pts: NDArray,
        valid: NDArray,
        ranges: NDArray,
    ) -> tuple[float, float]:
        cfg = self.config
        o = cfg.offset
        if beh == "goal_navigation":
            v, w = point_control(pose, wp, np.zeros(2), cfg.k_goal, o, cfg.cruise)
            return float(v), float(w)
        if beh == "goal_obstacle_avoidance" and self.avoid[b] is not None:
            av = self.avoid[b]
            assert av is not None
            d_max = av.radius + cfg.turning_radius
            v, w, _ = orbit_command(
                pose,
                av.centre,
                av.heading,
                d_max,
                av.beta_d,
                av.direction,
                k1=cfg.k_orbit,
                k2=cfg.k_orbit,
                o=o,
                v_cap=cfg.cruise,
            )
            return float(v), float(w)
        if beh == "wall_following" and self.wall[b] is not None:
            wm = self.wall[b]
            assert wm is not None
            # the virtual leader slides along the wall, kept level with the robot
            along = (pose[:2] - wm.point) @ wm.direction
            lead = float(np.clip(along + 0.3, -0.2, 0.6))
            wm.point = wm.point + min(cfg.wall_speed * self.dt, max(lead, 0.0)) * wm.direction
            target = wall_target(wm.point, wm.direction, wm.side, cfg.d_wall)
            v, w = point_control(
                pose, target, cfg.wall_speed * wm.direction, cfg.k_goal, o, cfg.cruise
            )
            return float(v), float(w)
        if beh == "reactive_avoidance":
            front = ranges[2:6].min()
            left, right = ranges[0:3].min(), ranges[5:8].min()
            turn = 1.0 if left > right else -1.0
            return 0.1 * float(front > 0.6), 0.5 * turn
        return 0.0, 0.0


def wrap(a: float) -> float:
    """Wrap an angle to (−π, π]."""
    return float(np.angle(np.exp(1j * a)))


def make_des_leader(sim: Any) -> DESLeader:
    """Leader-plugin factory, registered as ``"des"`` in :mod:`formation_env.profiles`."""
    return DESLeader(sim)
