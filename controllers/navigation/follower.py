"""The DES follower expert ``expert_policy("des", env)`` (thesis Sec. 5.3, 5.4.2).

Each follower runs the supervised ``O ∥ F`` automaton (Table 5.2) on events from its
own sonars and leader measurement (:mod:`controllers.navigation.perception`):

=============================  =========================================================
state (behaviour)              law
=============================  =========================================================
O1F2 formation keeping         the hybrid formation controller (Ch. 3–4), as ``"hybrid"``
O3F2 obstacle avoidance +      Eq. 5.5–5.6: hold d13 = d^d to the leader and
formation                      d23 = r + clearance to the obstacle (u2: its velocity,
                               differenced from the echoes: other robots are moving
                               obstacles)
O2F2 wall following +          Eq. 5.7–5.8: hold d13 = d^d, d23 = d_wall, β23 = ∓π/2
formation                      to a virtual robot sliding on the wall at speed v2
O2F1 wall following            the leader's wall following (Sec. 5.2.2), alone
O3F1 reactive avoidance        turn away from the nearest echo, creep forward
O1F1 stationary                stop
=============================  =========================================================

The leader's pose and velocities come from the measurement through the same α-β
tracker as the other experts (or from ``leader_state`` / ``leader_estimate`` fields).
The closed loop uses the static-FL forms (Eq. 5.6, 5.8) by default, which have no
singularity at v3 = 0; ``form="dynamic"`` runs the dynamic forms (Eq. 5.10, 5.12) with
the extension ξ = v3 continued from the last command, and the static ones while
|ξ| < 0.1 m/s, as the hybrid of Ch. 3 does.

:class:`ShieldedPolicy` wraps any batched policy (a learned one) with this expert as a
safety shield: in obstacle and wall states the expert's action replaces the policy's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.des import FOLLOWER_BEHAVIOURS, SupervisedDES, follower_des
from controllers.navigation.behaviours import point_control, wall_target
from controllers.navigation.extended import (
    ExtendedGains,
    obstacle_dynamic_command,
    obstacle_static_command,
    wall_dynamic_command,
    wall_static_command,
)
from controllers.navigation.perception import (
    PerceptionConfig,
    perceive_obstacle,
    perceive_wall,
    sonar_hits,
    track_wall,
)
from controllers.navigation.safety import EchoMemory, govern_speed
from controllers.planner import world_walls
from formation_env.kinematics import scale_velocity

__all__ = ["FORMS", "DESFollowerExpert", "FollowerConfig", "ShieldedPolicy", "des_expert"]


#: Forms of the extended controllers (Sec. 5.3): static or dynamic feedback linearization.
FORMS = ("static", "dynamic")
#: Below this |ξ| the dynamic form hands over to the static one: Eq. 5.10 and 5.12 are
#: singular at ξ = 0 (the hybrid of Ch. 3 switches the same way) [m/s].
_XI_SWITCH = 0.1


def _follower_perception() -> PerceptionConfig:
    return PerceptionConfig(
        obstacle_range=0.6, wall_range=0.6, release_margin=0.25, ahead_angle=1.2, release_angle=0.3
    )


@dataclass(frozen=True, kw_only=True)
class FollowerConfig:
    """Settings of the DES follower expert.

    Attributes:
        formation: Expert name of the formation-keeping law (state O1F2).
        form: ``"static"`` (Eq. 5.6, 5.8: output the offset point) or ``"dynamic"``
            (Eq. 5.10, 5.12: the origin, with the dynamic extension ξ = v3 integrated
            from a3 and the wall's virtual robot speed v2 from a2; below |ξ| = 0.1 m/s,
            where they are singular, the static forms) in O3F2 and O2F2.
        obstacle_clearance: d23^d = obstacle radius + robot radius + this [m].
        d_wall: Distance held from a wall in O2F2 / O2F1 [m].
        wall_speed: Slide speed of the lone wall follower (O2F1) [m/s].
        leader_margin: Echoes within this of the tracked leader are the leader [m].
        stop_distance: The speed governor (:mod:`controllers.navigation.safety`) keeps
            the body this far from every echo in its way [m].
        brake_gain: Governor bound v ≤ brake_gain · free travel near contact [1/s].
        echo_memory: Control steps of sonar echoes the governor remembers [-].
        velocity_smoothing: Low-pass factor of the obstacles' differenced velocity [-].
        gains: Extended-controller gains.
        perception: Sonar event thresholds and the geometry source.
    """

    formation: str = "hybrid"
    form: str = "static"
    obstacle_clearance: float = 0.5  # [m]
    d_wall: float = 0.6  # [m]
    wall_speed: float = 0.3  # [m/s]
    leader_margin: float = 0.6  # [m]
    stop_distance: float = 0.05  # [m]
    brake_gain: float = 1.0  # [1/s]
    echo_memory: int = 10  # [steps]
    wall_smoothing: float = 0.8  # [-]
    velocity_smoothing: float = 0.8  # [-]
    gains: ExtendedGains = field(default_factory=lambda: ExtendedGains(c=1.5))
    perception: PerceptionConfig = field(default_factory=_follower_perception)

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise ValueError(f"FollowerConfig.form must be one of {FORMS}, got {self.form!r}")
        for name in (
            "obstacle_clearance",
            "d_wall",
            "wall_speed",
            "leader_margin",
            "stop_distance",
            "brake_gain",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"FollowerConfig.{name} must be finite and > 0, got {value!r}")
        if not isinstance(self.echo_memory, int) or self.echo_memory < 1:
            raise ValueError(
                f"FollowerConfig.echo_memory must be an int >= 1, got {self.echo_memory!r}"
            )
        if not 0.0 <= self.wall_smoothing < 1.0:
            raise ValueError(
                f"FollowerConfig.wall_smoothing must be in [0, 1), got {self.wall_smoothing!r}"
            )
        if not 0.0 <= self.velocity_smoothing < 1.0:
            raise ValueError(
                "FollowerConfig.velocity_smoothing must be in [0, 1), "
                f"got {self.velocity_smoothing!r}"
            )


class DESFollowerExpert:
    """DES-supervised followers for a FormationEnv or FormationVectorEnv.

    Args:
        env: The env (its ``obs_layout``, ``config``, agents and simulator's map).
        config: Expert settings.

    Attributes:
        des: Supervised ``O ∥ F`` of every follower; unit ``b * N + k`` is follower k of
            world b (world 0 only for a single env).
    """

    def __init__(self, env: Any, config: FollowerConfig | None = None) -> None:
        from controllers.expert import expert_policy

        self.config = cfg = FollowerConfig() if config is None else config
        self.inner = expert_policy(cfg.formation, env)
        self.layout = dict(env.obs_layout)
        self.agents = list(getattr(env, "possible_agents", None) or env.agents)
        self.followers = [a for a in self.agents if a.startswith("follower_")]
        self.rows = np.array([self.agents.index(a) for a in self.followers], dtype=np.int64)
        self.N = len(self.followers)
        self.B = getattr(env, "num_envs", 1)
        self.dt = env.config.dt
        self.robot = env.config.robot
        sim = env.sim
        self.sim = sim
        self.walls = world_walls(sim.world)
        self.max_range = env.config.sonar.max_range
        self.memory = EchoMemory(
            (self.B, self.N), cfg.echo_memory, self.max_range, env.config.sonar.min_range
        )
        self.config = cfg = dataclasses.replace(
            cfg, perception=dataclasses.replace(cfg.perception, max_range=self.max_range)
        )
        plant, sup = follower_des()
        self.des = SupervisedDES(plant, sup, FOLLOWER_BEHAVIOURS, self.B * self.N)
        n = self.B * self.N
        self.unseen = np.zeros(n)  # time the leader has been invisible [s]
        self.free_for = np.zeros(n)  # time no obstacle has been perceived [s]
        self.xi = np.zeros(n)  # dynamic extension ξ = v3 of the dynamic forms [m/s]
        self.v2 = np.zeros(n)  # speed of the wall's virtual robot (dynamic form) [m/s]
        self.obstacle: list[tuple[NDArray, float] | None] = [None] * n
        self.obs_vel = np.zeros((n, 2))
        self.wall: list[tuple[NDArray, NDArray, int] | None] = [None] * n
        self.steps = 0

    def reset(self, units: NDArray | None = None) -> None:
        """Forget the DES states and memories (all followers, or the given units)."""
        ids = range(self.B * self.N) if units is None else [int(u) for u in units]
        for u in ids:
            self.obstacle[u] = None
            self.wall[u] = None
            self.unseen[u] = 0.0
            self.free_for[u] = 0.0
            self.xi[u] = self.v2[u] = 0.0
            self.obs_vel[u] = 0.0
        self.des.reset(ids)
        if units is None:
            self.memory.reset()
        else:
            for u in ids:
                self.memory.reset(divmod(u, self.N))
        if units is None:
            self.inner.reset()
            self.steps = 0

    # ------------------------------------------------------------------ API
    def __call__(self, obs: dict[str, NDArray]) -> dict[str, NDArray[np.float32]]:
        """Actions of one env's followers: {agent: (2,) float32}."""
        batch = np.stack([np.asarray(obs[a]) for a in self.agents])[None]
        act = self.act_batch(batch)
        return {a: act[0, i] for i, a in enumerate(self.agents) if a in self.followers}

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """Actions for a vector env: obs (B, A, D) → actions (B, A, 2) float32.

        Args:
            obs: Observations, shape (B, A, D).
            done: Worlds just reset, shape (B,): their automata restart.
        """
        obs = np.asarray(obs, dtype=float)
        B = obs.shape[0]
        if done is not None and np.any(done):
            for world in np.flatnonzero(done):
                self.reset(np.arange(world * self.N, (world + 1) * self.N))
            if self.inner.tracker.seen is not None:
                mask = np.broadcast_to(
                    np.asarray(done, bool)[:, None], self.inner.tracker.seen.shape
                )
                self.inner.tracker.reset(mask)
        rows = obs[:, self.rows]  # (B, N, D)
        ps = self.inner.pair_state(rows)
        v_f, w_f = self.inner.controller(ps, self.dt)
        v = np.broadcast_to(v_f, (B, self.N)).copy()
        w = np.broadcast_to(w_f, (B, self.N)).copy()
        L = self.layout
        own = rows[..., L["pose"]]
        sonar = rows[..., L["sonar"]]
        visible = rows[..., L["leader_visible"]][..., 0] > 0.5
        pts, valid = sonar_hits(own, sonar, self.max_range)
        now = self.steps * self.dt
        for b in range(B):  # per-follower DES logic
            for k in range(self.N):
                u = int(b * self.N + k)
                out = self._step(
                    u,
                    own[b, k],
                    sonar[b, k],
                    pts[b, k],
                    valid[b, k],
                    bool(visible[b, k]),
                    ps,
                    (b, k),
                    now,
                )
                if out is not None:
                    v[b, k], w[b, k] = out
        self.steps += 1
        rob = self.robot
        v, w = scale_velocity(v, w, rob.v_max, rob.w_max)
        self.memory.update(own, sonar)
        v = self._govern(own, v, w)
        self.xi[: B * self.N] = v.reshape(-1)  # the dynamic forms continue from the command
        act = np.zeros((B, len(self.agents), 2), dtype=np.float32)
        act[:, self.rows] = np.clip(np.stack([v / rob.v_max, w / rob.w_max], -1), -1, 1)
        return act

    def _govern(self, own: NDArray, v: NDArray, w: NDArray) -> NDArray:
        """Never faster than one can stop before a remembered echo in the way; ω is kept."""
        rob, c = self.robot, self.config
        return govern_speed(
            v,
            w,
            self.memory.local(own),
            radius=rob.radius,
            a_max=rob.a_max,
            dt=self.dt,
            gain=c.brake_gain,
            gap=c.stop_distance,
        )

    def govern(self, obs: NDArray, actions: NDArray) -> NDArray[np.float32]:
        """Any followers' actions (B, A, 2) through this step's speed governor.

        Call after :meth:`act_batch` of the same step (it stores the echoes).
        """
        rob = self.robot
        act = np.asarray(actions, dtype=np.float32).copy()
        own = np.asarray(obs, dtype=float)[:, self.rows][..., self.layout["pose"]]
        v = act[:, self.rows, 0] * rob.v_max
        w = act[:, self.rows, 1] * rob.w_max
        act[:, self.rows, 0] = np.clip(self._govern(own, v, w) / rob.v_max, -1.0, 1.0)
        return act

    def states(self, world: int = 0) -> list[str]:
        """DES state of every follower of one world."""
        return [self.des.state[world * self.N + k] for k in range(self.N)]

    # ------------------------------------------------------------------ one follower
    def _passed(self, u: int, pose: NDArray) -> bool:
        """The remembered obstacle is behind the robot (as it drives) or beyond its clearance.

        Free space ahead alone is not enough to leave O3F2: abeam of the obstacle the
        formation law would cut back toward a slot on its far side.
        """
        mem = self.obstacle[u]
        if mem is None:
            return True
        centre, radius = mem
        rel = centre - pose[:2]
        gap = float(np.linalg.norm(rel)) - radius - self.robot.radius
        travel = 1.0 if self.xi[u] >= 0.0 else -1.0  # the way the robot is driving
        heading = travel * np.array([np.cos(pose[2]), np.sin(pose[2])])
        return bool(rel @ heading < -radius or gap >= self.config.obstacle_clearance)

    def _integrate(self, xi: float, a3: float) -> float:
        """ξ after one step of a3 within the acceleration and speed limits."""
        rob = self.robot
        a3 = float(np.clip(a3, -rob.a_max, rob.a_max))
        return float(np.clip(xi + a3 * self.dt, -rob.v_max, rob.v_max))

    def _step(
        self,
        u: int,
        pose: NDArray,
        ranges: NDArray,
        pts: NDArray,
        valid: NDArray,
        visible: bool,
        ps: Any,
        idx: tuple[int, int],
        now: float,
    ) -> tuple[float, float] | None:
        cfg, pc = self.config, self.config.perception
        b, k = idx
        lp, lv = ps.leader_pose[b, k], ps.leader_vel[b, k]
        slot = ps.slot[b, k]
        self.unseen[u] = 0.0 if visible else self.unseen[u] + self.dt
        q = self.des.state[u]
        events: list[str] = []
        if q.endswith("F2") and self.unseen[u] > pc.lost_after:
            events.append("gamma1")
        elif q.endswith("F1") and visible:
            events.append("gamma2")
        circ = self.sim.circles[b]
        avoiding = q.startswith("O3")
        ob = perceive_obstacle(
            pose,
            pts,
            valid,
            ranges,
            pc,
            pc.obstacle_range + (pc.release_margin if avoiding else 0.0),
            segments=self.walls,
            circles=circ,
            robot_radius=self.robot.radius,
            ahead_angle=pc.ahead_angle + (pc.release_angle if avoiding else 0.0),
        )
        if ob is not None and np.linalg.norm(ob.centre - lp[:2]) < cfg.leader_margin + ob.radius:
            ob = None  # the leader itself: formation control keeps that distance
        wall = perceive_wall(
            pose,
            pts,
            valid,
            ranges,
            pc,
            pc.wall_range + (pc.release_margin if q.startswith("O2") else 0.0),
            segments=self.walls,
        )
        if wall is not None:
            rel = lp[:2] - wall.point
            n = np.array([-wall.direction[1], wall.direction[0]])
            if abs(rel @ n) < self.robot.radius + 0.2 and abs(rel @ wall.direction) < 0.8:
                wall = None  # the leader's flank alongside echoes like a wall
        if ob is not None and wall is not None:
            n = np.array([-wall.direction[1], wall.direction[0]])
            if abs((ob.centre - wall.point) @ n) < 0.25 + (
                ob.radius if ob.kind == "circle" else 0.0
            ):
                ob = None  # an echo of the wall alongside, not an obstacle
        if ob is not None:
            prev = self.obstacle[u]
            # only a robot's echo moves as a body: a fitted centre drifts with the viewpoint
            if (
                ob.kind == "robot"
                and prev is not None
                and np.linalg.norm(prev[0] - ob.centre) < 0.3
            ):
                a = cfg.velocity_smoothing
                self.obs_vel[u] = a * self.obs_vel[u] + (1 - a) * (ob.centre - prev[0]) / self.dt
            else:
                self.obs_vel[u] = 0.0
            self.obstacle[u] = (ob.centre.copy(), ob.radius)
        self.free_for[u] = self.free_for[u] + self.dt if ob is None else 0.0
        if q.startswith("O3"):
            if self.free_for[u] >= pc.release_after and self._passed(u, pose):
                events.append("beta3")
        elif ob is not None:
            events.append("beta1")
        else:
            if q.startswith("O1") and wall is not None:
                events.append("beta2")
                self.wall[u] = (wall.point.copy(), wall.direction.copy(), wall.side)
            elif q.startswith("O2") and wall is None:
                events.append("beta3")
            elif q.startswith("O2") and wall is not None and (mem := self.wall[u]) is not None:
                point, direction, side = mem
                self.wall[u] = (*track_wall(point, direction, wall, cfg.wall_smoothing), side)
        for e in events:
            self.des.fire(u, e, now)
        for e in ("gamma3", "beta4", "beta5"):
            self.des.fire(u, e, now)
        beh = self.des.behaviour(u)
        if beh == "formation_keeping":
            return None
        if beh == "stationary":
            return 0.0, 0.0
        if beh == "obstacle_avoidance_formation" and self.obstacle[u] is not None:
            centre, radius = self.obstacle[u]  # type: ignore[misc]
            ov = self.obs_vel[u]
            speed = float(np.linalg.norm(ov))
            moving = speed > 0.05
            p2 = np.array([centre[0], centre[1], np.arctan2(ov[1], ov[0]) if moving else 0.0])
            u2 = np.array([speed if moving else 0.0, 0.0])
            d23 = radius + self.robot.radius + cfg.obstacle_clearance
            xi = float(self.xi[u])
            if cfg.form == "static" or abs(xi) < _XI_SWITCH:
                # the static law holds the offset point o ahead of the centre: heading at
                # the obstacle, the body trails it by o, so the point keeps o more
                d_point = d23 + cfg.gains.offset
                v3, w3 = obstacle_static_command(
                    lp, lv, p2, u2, pose, [slot[0], d_point], cfg.gains
                )
                return float(v3), float(w3)
            a3, w3 = obstacle_dynamic_command(
                lp, lv, ps.leader_acc[b, k], p2, u2, np.zeros(2), pose, xi, [slot[0], d23],
                cfg.gains,
            )  # fmt: skip
            return self._integrate(xi, float(a3)), float(w3)
        if beh in ("wall_following_formation", "wall_following") and self.wall[u] is not None:
            point, direction, side = self.wall[u]  # type: ignore[misc]
            if beh == "wall_following":
                along = (pose[:2] - point) @ direction
                point = point + max(min(cfg.wall_speed * self.dt, along + 0.3), 0.0) * direction
                self.wall[u] = (point, direction, side)
                target = wall_target(point, direction, side, cfg.d_wall)
                vv, ww = point_control(
                    pose, target, cfg.wall_speed * direction, 0.6, cfg.gains.offset, cfg.wall_speed
                )
                return float(vv), float(ww)
            p2 = np.array([point[0], point[1], np.arctan2(direction[1], direction[0])])
            z_d = [slot[0], cfg.d_wall, -side * np.pi / 2]
            vmax = self.robot.v_max
            xi = float(self.xi[u])
            if cfg.form == "static" or abs(xi) < _XI_SWITCH:
                vs, ws, v2_cmd = wall_static_command(lp, lv, p2, pose, z_d, cfg.gains)
                v_out, w_out = float(vs), float(ws)
                v2 = float(np.clip(v2_cmd, -vmax, vmax))
                self.v2[u] = v2  # the dynamic form continues from here
            else:
                a3, wd, a2 = wall_dynamic_command(
                    lp, lv, ps.leader_acc[b, k], p2, self.v2[u], pose, xi, z_d, cfg.gains
                )
                v_out, w_out = self._integrate(xi, float(a3)), float(wd)
                v2 = float(np.clip(self.v2[u] + float(a2) * self.dt, -vmax, vmax))
                self.v2[u] = v2
            self.wall[u] = (point + v2 * self.dt * direction, direction, side)  # slide, ω2 = 0
            return v_out, w_out
        if beh == "reactive_avoidance":
            left, right = ranges[0:3].min(), ranges[5:8].min()
            return 0.1 * float(ranges[2:6].min() > 0.6), 0.5 * (1.0 if left > right else -1.0)
        return None


class ShieldedPolicy:
    """Any batched policy behind the DES shield (SPEC §6, issue item 5).

    The expert runs alongside the policy every step (its automata and echo memory stay
    current). In the obstacle and wall states (where the supervisor enables β4/β5) the
    expert's action replaces the policy's; in every state the policy's speed passes
    through the expert's braking-distance governor.

    Args:
        policy: ``act_batch(obs (B, A, D)) -> actions (B, A, 2)`` or a callable of the same.
        expert: The :class:`DESFollowerExpert` of the same env.
        enabled: Override in obstacle and wall states (False: the policy's actions).
        govern: Also govern the policy's speed in the other states.

    Attributes:
        overrides: Follower-steps whose action the expert replaced, so far.
    """

    def __init__(
        self, policy: Any, expert: DESFollowerExpert, enabled: bool = True, govern: bool = True
    ) -> None:
        self.policy = getattr(policy, "act_batch", policy)
        self.expert = expert
        self.enabled = enabled
        self.govern = govern
        self.overrides = 0

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """The policy's actions, shielded."""
        expert_act = self.expert.act_batch(obs, done)
        act = np.asarray(self.policy(obs), dtype=np.float32).copy()
        if not self.enabled:
            return act
        N = self.expert.N
        for u in range(obs.shape[0] * N):
            b, k = divmod(u, N)
            row = self.expert.rows[k]
            shielded = self.expert.des.shield(u, act[b, row], expert_act[b, row])
            self.overrides += int(not np.array_equal(shielded, act[b, row]))
            act[b, row] = shielded
        return self.expert.govern(obs, act) if self.govern else act


def des_expert(env: Any, **settings: Any) -> DESFollowerExpert:
    """``expert_policy("des", env, **settings)``: settings are :class:`FollowerConfig` fields."""
    return DESFollowerExpert(env, FollowerConfig(**settings))
