"""The batched simulator: B worlds × R robots stepped together (thesis Sec. 2.1, 3.1.1).

One :class:`Simulator` serves the single env (B = 1) and :func:`formation_env.vector_env`
alike; there is no second copy of the dynamics. Robot 0 of every world is the leader,
robots 1..N the followers. State arrays are shaped ``(B, R, …)``.

A step: commands → curvature-preserving scaling → acceleration limits → wheel-slip
noise → exact arc integration and collision resolution, in sub-steps with a swept test
when a period's move is long (numba, :func:`formation_env.kernels.move`) → sensing:
sonar ray casting (numba), the leader measurement with range limit and wall occlusion (numba),
own-pose noise, the communication channel.

Randomness: every world has its own episode seed (a ``SeedSequence``) that spawns the
spawn, noise and leader-profile generators, so a world's trajectory depends only on its
seed, never on B or on the other worlds. Gaussian noise is drawn per world in blocks of
:data:`NOISE_BLOCK` steps (one generator call per world every 32 steps, not one per step).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtri

from formation_env import kernels
from formation_env.config import FormationConfig
from formation_env.geometry import (
    feasible_slots,
    formation_errors,
    segment_distance,
    slot_position,
)
from formation_env.kinematics import wrap_angle
from formation_env.profiles import WARMUP_COMMAND, LeaderContext, LeaderDriver
from formation_env.registry import LEADERS
from formation_env.robot import P3AT_SONARS

__all__ = [
    "ARRIVAL_SLOT_RADIUS",
    "MAX_SEED",
    "NOISE_BLOCK",
    "START_STEP",
    "Simulator",
    "StepResult",
    "check_seed",
]

#: Team arrival: every follower within this distance of its feasible slot [m].
ARRIVAL_SLOT_RADIUS = 0.75

#: Steps of Gaussian noise drawn per world and generator call.
NOISE_BLOCK = 32
#: Seeds are ints in [0, MAX_SEED) (numpy's ``SeedSequence`` pool holds 128 bits).
MAX_SEED = 2**128
#: Spacing of the leader starts tried along a map's route [m] (see :meth:`Simulator.reset`).
START_STEP = 0.25
_COLLISION_PASSES = 6
#: Worlds due for new noise from which the refill is spread over threads.
_THREADED_REFILL = 64
_POOL: ThreadPoolExecutor | None = None


def check_seed(seed: object, name: str = "seed") -> int | None:
    """A seed as a Python int (or None), so that ``seed + b`` never wraps.

    Raises:
        ValueError: not None and not an int (or numpy integer) in [0, MAX_SEED).
    """
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{name} must be None or an int in [0, 2**128), got {seed!r}")
    value = int(seed)
    if not 0 <= value < MAX_SEED:
        raise ValueError(f"{name} must be None or an int in [0, 2**128), got {value!r}")
    return value


def _respawned(seq: np.random.SeedSequence, n_children: int) -> np.random.SeedSequence:
    """``seq`` as it was when it had spawned ``n_children`` children."""
    return np.random.SeedSequence(
        seq.entropy, spawn_key=seq.spawn_key, pool_size=seq.pool_size, n_children_spawned=n_children
    )


def _pool_size() -> int:
    return max(1, min(4, os.cpu_count() or 1))


def _refill_pool() -> ThreadPoolExecutor:
    """The process-wide thread pool of the noise refill (made on first use)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=_pool_size(), thread_name_prefix="formation-noise")
    return _POOL


@dataclass(frozen=True)
class StepResult:
    """What one batched step produced (every array fresh, shapes per world)."""

    obs: NDArray[np.float32]  # (B, A, D)
    rewards: NDArray[np.float64]  # (B, A)
    terminated: NDArray[np.bool_]  # (B,)
    truncated: NDArray[np.bool_]  # (B,)


class Simulator:
    """B formation worlds stepped in one call.

    Args:
        config: The scenario.
        num_worlds: B ≥ 1.

    Attributes:
        pose: True poses, shape (B, R, 3) [m, m, rad].
        vel: Applied velocities (v, ω) after scaling and limits, shape (B, R, 2).
        acc: Applied accelerations (a, α), shape (B, R, 2) [m/s², rad/s²].
        circles: Obstacles per world, shape (B, K, 3).
        step_count: Steps since each world's reset, shape (B,).
        collisions: Collision events (contact onsets) this episode, shape (B, R).
        contact: Robots in contact after this step's resolution, shape (B, R).
        goal_reached: The leader is within ``goal_radius`` of the goal, shape (B,).
        team_arrived: Team arrival (see :meth:`step`), shape (B,).
        slot_xy: Each follower's feasible slot
            (:func:`~formation_env.geometry.feasible_slots`), shape (B, N, 2) [m].
        slot_found: False where no feasible point was found (``slot_xy`` is then the
            nominal slot), shape (B, N).
        slot_error: Distance of each follower from its feasible slot, shape (B, N) [m].
        sonar: Last true sonar ranges, shape (B, R, 16) [m].
        layout: Observation field → slice.
    """

    def __init__(self, config: FormationConfig, num_worlds: int = 1) -> None:
        if not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_worlds!r}")
        cfg = self.config = config
        world = self.world = config.world
        B = self.B = num_worlds
        self.slots = config.slots  # (N, 3)
        N = self.N = len(self.slots)
        R = self.R = N + 1
        self.leader_index = config.leader_index  # (N,)
        self.leader_learns = config.leader_learns
        self.agent_robots = np.arange(R) if self.leader_learns else np.arange(1, R)
        self.A = len(self.agent_robots)
        self.segments = np.ascontiguousarray(world.segments, dtype=np.float64)
        self._rooms = np.array(list(world.rooms.values()), dtype=np.float64).reshape(-1, 4)
        self.circles = np.zeros((B, world.n_circles, 3))
        self.circles[:] = world.circles if not world.random_circles else 0.0
        self.ray_xy, self.ray_angle = kernels.sonar_rays(
            P3AT_SONARS, cfg.sonar.cone_width, cfg.sonar.rays_per_cone
        )
        self.n_sonars = len(P3AT_SONARS)
        self._kernels = kernels.compiled(B * R)
        rob = cfg.robot
        self._limits = np.array([rob.v_max, rob.w_max, rob.a_max, rob.alpha_max])
        self._slip_std = np.array([cfg.motion.v_std, cfg.motion.w_std])
        self.communicated = cfg.leader_info == "communicated"
        self.sensor = cfg.sensor
        self.layout = self._make_layout()
        self.obs_dim = max(s.stop for s in self.layout.values())
        policy = cfg.leader_policy
        if isinstance(policy, str) and policy in LEADERS:
            context = LeaderContext(config=cfg, num_worlds=B, layout=dict(self.layout))
            policy = LEADERS.make(policy, context)
        #: The scripted leader's policy object (None for a profile name or a learner).
        self.scripted_leader = None if isinstance(policy, str) else policy
        #: The scripted leader acts on its own observation row (noisy sensors), not the
        #: true state: the rows of robots 0..R-1 are written, and agents see 1..R-1.
        self.leader_observes = bool(getattr(policy, "observes", False)) and not self.leader_learns
        self.driver = None if self.leader_learns else LeaderDriver(policy, B, route=world.route)
        # noise channels of one step: (name, width); all standard normal
        chans = [("motion", 2 * R), ("sonar", self.n_sonars * R), ("meas", 3 * N), ("pose", 3 * R)]
        if self.communicated:
            chans += [("comm", 7 * N), ("drop", N)]
        self._noise_slices: dict[str, slice] = {}
        start = 0
        for name, width in chans:
            self._noise_slices[name] = slice(start, start + width)
            start += width
        self._noise_buf = np.zeros((B, NOISE_BLOCK, start), dtype=np.float32)
        self._noise_pos = np.full(B, NOISE_BLOCK, dtype=np.int64)
        self._noise_rng: list[np.random.Generator | None] = [None] * B
        self._drop_z = float(ndtri(cfg.comm.dropout)) if cfg.comm.dropout > 0 else -np.inf
        # state
        self.pose = np.zeros((B, R, 3))
        self.vel = np.zeros((B, R, 2))
        self.acc = np.zeros((B, R, 2))
        self.step_count = np.zeros(B, dtype=np.int64)
        self.collisions = np.zeros((B, R), dtype=np.int64)
        self.contact = np.zeros((B, R), dtype=bool)
        self.prev_action = np.zeros((B, self.A, 2))
        self.sonar = np.full((B, R, self.n_sonars), cfg.sonar.max_range)
        self.occluded = np.zeros((B, N), dtype=bool)
        self.goal_reached = np.zeros(B, dtype=bool)
        self.team_arrived = np.zeros(B, dtype=bool)
        self._bonus_paid = np.zeros(B, dtype=bool)
        self.slot_xy = np.zeros((B, N, 2))
        self.slot_found = np.ones((B, N), dtype=bool)
        self.slot_error = np.zeros((B, N))
        self._goal_dist = np.zeros(B)
        # comm ring buffer of the leaders' true states: slot _hist_pos is the newest,
        # the next one (cyclically) is `delay` steps old
        self._leaders, self._leader_slot = np.unique(self.leader_index, return_inverse=True)
        depth = cfg.comm.delay + 1 if self.communicated else 1
        self._hist = np.zeros((B, depth, len(self._leaders), 7))
        self._hist_pos = 0
        self.received = np.zeros((B, N, 7))
        self._meta: list[np.random.SeedSequence | None] = [None] * B
        self._first_row = 0 if (self.leader_learns or self.leader_observes) else 1
        self._rows = np.zeros((B, R - self._first_row, self.obs_dim), dtype=np.float32)
        self.err = np.zeros((B, N, 3))
        self.visible = np.zeros((B, N), dtype=bool)
        sn, L, ns = self.sensor, self.layout, self._noise_slices
        self._sensor_std = np.array(
            [
                sn.sonar_std,
                sn.sonar_rel_std,
                sn.range_std,
                sn.bearing_std,
                sn.orientation_std,
                sn.pose_xy_std,
                sn.pose_theta_std,
            ]
        )
        names = (
            "sonar",
            "leader_measurement",
            "leader_visible",
            "pose",
            "velocity",
            "slot",
            "goal",
            "leader_state",
        )
        self._layout_at = np.array([L[n].start if n in L else -1 for n in names], dtype=np.int64)
        self._noise_at = np.array([ns["sonar"].start, ns["meas"].start, ns["pose"].start])
        goal = world.goal
        self._goal = np.array([0.0, 0.0, 0.0]) if goal is None else np.array([*goal, 1.0])

    # ------------------------------------------------------------------ layout
    def _make_layout(self) -> dict[str, slice]:
        fields_ = [
            ("sonar", self.n_sonars),
            ("leader_measurement", 3),
            ("leader_visible", 1),
            ("pose", 3),
            ("velocity", 2),
            ("slot", 3),
            ("goal", 2),
        ]
        if self.communicated:
            fields_.append(("leader_state", 7))
        if self.config.ego_obs:
            fields_.append(("slot_ego", 2))
            if self.communicated:
                fields_.append(("leader_ego", 5))
        layout, start = {}, 0
        for name, width in fields_:
            layout[name] = slice(start, start + width)
            start += width
        return layout

    # ------------------------------------------------------------------ reset
    def reset(self, ids: NDArray | None = None, seeds: list[int | None] | None = None) -> None:
        """Start new episodes in the worlds ``ids`` (all by default), all or nothing.

        When the map's start does not fit the formation, the leader's start moves along
        the map's route (:attr:`WorldMap.route`, from the start through its waypoints,
        in steps of :data:`START_STEP`, heading along the route) to the first place
        where every follower can be placed.

        Args:
            ids: World indices, shape (k,).
            seeds: One seed per world (None: continue that world's seed stream, or fresh
                OS entropy on its first reset); ints in [0, :data:`MAX_SEED`).

        Raises:
            ValueError: a seed is not None or an int in range; or the robots could not be
                placed without overlap anywhere on the start or the route; or the leader
                policy's ``reset`` refused the map (naming ``FormationConfig.leader``). Any
                error leaves every world as it was before the call.
        """
        ids = np.arange(self.B) if ids is None else np.asarray(ids, dtype=np.int64)
        seeds = [None] * len(ids) if seeds is None else [check_seed(s) for s in seeds]
        if len(seeds) != len(ids):
            raise ValueError(f"seeds must give one seed per world ({len(ids)}), got {len(seeds)}")
        with self.atomic(ids):
            self._reset(ids, seeds)

    @contextlib.contextmanager
    def atomic(self, ids: NDArray | None = None) -> Iterator[None]:
        """Undo every change a block makes to the worlds ``ids`` (all) if it raises.

        Covers the worlds' state arrays, seed streams, noise generators and the scripted
        leader's state; the other worlds must not change inside the block.
        """
        ids = np.arange(self.B) if ids is None else np.asarray(ids, dtype=np.int64)
        saved = self._save(ids)
        try:
            yield
        except BaseException:
            self._restore(ids, saved)
            raise

    def _reset(self, ids: NDArray, seeds: list[int | None]) -> None:
        profile_rngs = []
        waypoint = np.zeros(len(ids), dtype=np.int64)
        for q, (b, seed) in enumerate(zip(ids, seeds)):  # reset only: one seed per world
            if seed is not None or self._meta[b] is None:
                self._meta[b] = np.random.SeedSequence(seed)
            episode = self._meta[b].spawn(1)[0]
            spawn_ss, noise_ss, profile_ss = episode.spawn(3)
            spawn_rng = np.random.default_rng(spawn_ss)
            self._noise_rng[b] = np.random.default_rng(noise_ss)
            self._noise_pos[b] = NOISE_BLOCK
            profile_rngs.append(np.random.default_rng(profile_ss))
            self.circles[b] = self.world.sample_circles(spawn_rng)
            self.pose[b], waypoint[q] = self._spawn(spawn_rng, self.circles[b])
        self.vel[ids] = 0.0
        self.acc[ids] = 0.0
        self.step_count[ids] = 0
        self.collisions[ids] = 0
        self.contact[ids] = False
        self.prev_action[ids] = 0.0
        self.goal_reached[ids] = False
        self.team_arrived[ids] = False
        self._bonus_paid[ids] = False
        if self.driver is not None:
            try:
                self.driver.reset(ids, profile_rngs, circles=self.circles[ids])
            except (ValueError, TypeError) as err:  # a leader plugin that cannot start here
                policy = self.config.leader_policy
                name = policy if isinstance(policy, str) else getattr(policy, "__name__", policy)
                raise (ValueError if isinstance(err, ValueError) else TypeError)(
                    f"FormationConfig.leader {name!r} could not start in scenario "
                    f"{self.config.scenario!r}: {err}"
                ) from err
            self.driver.waypoint[ids] = waypoint  # the route's next waypoint from the start
        self.received[ids] = self._true_state()[ids][:, self.leader_index]
        self._goal_dist[ids] = self._distance_to_goal()[ids]
        noise = self._take_noise(ids)
        if self.communicated:
            self._communicate(ids, noise, initial=True)
        self._sense(ids, noise)

    #: Per-world state arrays (leading axis B) that a reset writes.
    _WORLD_ARRAYS = (
        "pose",
        "vel",
        "acc",
        "step_count",
        "collisions",
        "contact",
        "prev_action",
        "sonar",
        "occluded",
        "goal_reached",
        "team_arrived",
        "_bonus_paid",
        "slot_xy",
        "slot_found",
        "slot_error",
        "_goal_dist",
        "_hist",
        "received",
        "_rows",
        "circles",
        "_noise_buf",
        "_noise_pos",
        "err",
        "visible",
    )

    def _save(self, ids: NDArray) -> dict[str, Any]:
        """What a reset of ``ids`` may change: their rows, generators and the leader's state."""
        saved: dict[str, Any] = {n: getattr(self, n)[ids].copy() for n in self._WORLD_ARRAYS}
        # a seed stream changes only its count of children; a generator only its state
        saved["_meta"] = [(m, m.n_children_spawned) if m else None for m in self._meta_of(ids)]
        saved["_noise_rng"] = [
            (g, g.bit_generator.state) if g else None for g in (self._noise_rng[b] for b in ids)
        ]
        if self.driver is not None:
            d = self.driver
            saved["driver"] = (d.waypoint.copy(), d.coef[ids].copy())
            if callable(getattr(d.policy, "reset", None)):  # a stateful policy or plugin
                saved["policy"] = copy.deepcopy(d.policy, self._shared_memo())
        return saved

    def _shared_memo(self) -> dict[int, Any]:
        """A deepcopy memo of what a leader plugin may share with this simulator and
        must keep sharing in its copy: the simulator, its config, layout slices and
        arrays (the copy restored after a failed reset is the policy as it was)."""
        shared: list[Any] = [self, self.config, *self.layout.values()]
        shared += [v for k, v in vars(self).items() if k not in ("driver", "scripted_leader")]
        shared += [getattr(self.config, f.name) for f in dataclasses.fields(self.config)]
        return {id(x): x for x in shared}

    def _meta_of(self, ids: NDArray) -> list[np.random.SeedSequence | None]:
        return [self._meta[b] for b in ids]

    def _restore(self, ids: NDArray, saved: dict[str, Any]) -> None:
        """Undo a failed reset of ``ids`` (the other worlds were not touched)."""
        for n in self._WORLD_ARRAYS:
            getattr(self, n)[ids] = saved[n]
        for q, b in enumerate(ids):
            meta, rng = saved["_meta"][q], saved["_noise_rng"][q]
            self._meta[b] = None if meta is None else _respawned(*meta)
            if rng is not None:
                rng[0].bit_generator.state = rng[1]
            self._noise_rng[b] = None if rng is None else rng[0]
        if self.driver is not None:
            self.driver.waypoint, self.driver.coef[ids] = saved["driver"]
            if "policy" in saved:
                if self.scripted_leader is self.driver.policy:
                    self.scripted_leader = saved["policy"]
                self.driver.policy = saved["policy"]

    def _spawn(self, rng: np.random.Generator, circles: NDArray) -> tuple[NDArray, int]:
        """Poses of one world: the leader at its start, followers near their slots.

        The map's start is tried first; if the followers do not fit there, the places
        along the map's route where the noise-free formation fits, in order.

        Returns:
            ``(pose (R, 3), w)``: the poses and the route waypoint the leader heads for.
        """
        cfg = self.config
        pose, failed = self._place(rng, circles, self.world.start)
        if pose is not None:
            return pose, 0
        for start, w in self._route_starts():
            if self._fits(start, circles):
                pose, _ = self._place(rng, circles, start)
                if pose is not None:
                    return pose, w
        where = " or anywhere along its route" if len(self.world.route) else ""
        raise ValueError(
            f"could not place follower_{failed} without overlap in scenario "
            f"{cfg.scenario!r} after spawn_max_tries={cfg.spawn_max_tries} draws: the "
            f"formation does not fit the map's start area{where}; choose another formation, "
            f"fewer followers or a smaller spacing"
        )

    def _place(
        self, rng: np.random.Generator, circles: NDArray, start: NDArray
    ) -> tuple[NDArray | None, int]:
        """Draw the followers around a leader at ``start``: ``(pose, -1)`` or ``(None, k)``
        when follower k found no free place in ``spawn_max_tries`` draws.

        A follower is drawn about its slot, and only where it sees its leader (no wall
        between them) in the leader's room when the map names rooms: a follower never
        starts cut off from its team. A slot in free space behind a wall or in another
        room is first moved to its feasible slot
        (:func:`~formation_env.geometry.feasible_slots`); one inside a wall, an
        obstacle or out of bounds is not (the formation does not fit here, and the
        start moves along the route).
        """
        cfg = self.config
        r = cfg.robot.radius
        pose = np.zeros((self.R, 3))
        pose[0] = start
        for k in range(self.N):  # reset only; each follower placed after its leader
            lead = pose[self.leader_index[k]]
            d, beta, _ = self.slots[k]
            ang = lead[2] + beta
            centre = lead[:2] + d * np.array([np.cos(ang), np.sin(ang)])
            if self._free(centre, pose[:0, :2], circles, r) and not self._in_sight(
                lead[:2], centre
            ):
                moved, _ = feasible_slots(
                    lead[None, None, :2], centre[None, None], self.segments, circles[None],
                    self.world.bounds, r, rooms=self._rooms, separate=False,
                    doors=self.world.doors,
                )  # fmt: skip
                centre = moved[0, 0]
            for _try in range(cfg.spawn_max_tries):
                xy = centre + rng.normal(0.0, cfg.spawn_xy_std, 2)
                th = wrap_angle(lead[2] + rng.normal(0.0, cfg.spawn_theta_std))
                if self._free(xy, pose[: k + 1, :2], circles, r) and self._in_sight(lead[:2], xy):
                    pose[k + 1] = (xy[0], xy[1], th)
                    break
            else:
                return None, k
        return pose, -1

    def _fits(self, start: NDArray, circles: NDArray) -> bool:
        """Whether the leader and every follower at its exact slot are free at ``start``."""
        r = self.config.robot.radius
        if not self._free(start[:2], np.zeros((0, 2)), circles, r):
            return False
        pose = np.zeros((self.R, 3))
        pose[0] = start
        for k in range(self.N):  # reset only
            lead = pose[self.leader_index[k]]
            d, beta, _ = self.slots[k]
            xy = lead[:2] + d * np.array([np.cos(lead[2] + beta), np.sin(lead[2] + beta)])
            if not self._free(xy, pose[: k + 1, :2], circles, r):
                return False
            pose[k + 1] = (xy[0], xy[1], lead[2])
        return True

    def _route_starts(self) -> list[tuple[NDArray, int]]:
        """Leader starts along the route, every :data:`START_STEP` metres after the map's.

        Each is ``(pose [x, y, θ], w)``: heading along its leg, toward waypoint w. Places
        within ``goal_radius`` of the goal are left out (the episode would end at once).
        """
        w_map, goal_radius = self.world, self.config.goal_radius
        pts = np.concatenate([w_map.start[None, :2], w_map.route])
        out: list[tuple[NDArray, int]] = []
        for w in range(len(pts) - 1):  # reset only, a few legs
            a, e = pts[w], pts[w + 1] - pts[w]
            length = float(np.hypot(*e))
            if length < 1e-9:
                continue
            heading = float(np.arctan2(e[1], e[0]))
            first = START_STEP if w == 0 else 0.0
            for s_ in np.arange(first, length, START_STEP):
                xy = a + s_ / length * e
                if w_map.goal is not None and np.hypot(*(xy - w_map.goal)) < goal_radius:
                    continue
                out.append((np.array([xy[0], xy[1], heading]), w))
        return out

    def _in_sight(self, a: NDArray, b: NDArray) -> bool:
        """Whether no wall crosses the segment a -> b and, when the map names rooms and
        a stands in one, b lies in that room too."""
        s = self.segments
        if len(s):
            ab, e = b - a, s[:, 2:] - s[:, :2]
            side_1 = ab[0] * (s[:, 1] - a[1]) - ab[1] * (s[:, 0] - a[0])
            side_2 = ab[0] * (s[:, 3] - a[1]) - ab[1] * (s[:, 2] - a[0])
            side_a = e[:, 0] * (a[1] - s[:, 1]) - e[:, 1] * (a[0] - s[:, 0])
            side_b = e[:, 0] * (b[1] - s[:, 1]) - e[:, 1] * (b[0] - s[:, 0])
            if np.any((side_1 * side_2 < 0) & (side_a * side_b < 0)):
                return False
        rooms = self._rooms
        home = (rooms[:, 0] < a[0]) & (a[0] < rooms[:, 1])
        home &= (rooms[:, 2] < a[1]) & (a[1] < rooms[:, 3])
        if home.any():
            q = rooms[np.argmax(home)]
            return bool(q[0] < b[0] < q[1] and q[2] < b[1] < q[3])
        return True

    def _free(self, xy: NDArray, others: NDArray, circles: NDArray, r: float) -> bool:
        """Whether a disc of radius r at xy clears robots, circles, walls and bounds."""
        margin = 0.05
        if len(others) and np.min(np.hypot(*(others - xy).T)) < 2 * r + margin:
            return False
        if len(circles) and np.any(np.hypot(*(circles[:, :2] - xy).T) < r + circles[:, 2] + margin):
            return False
        if len(self.segments) and np.min(segment_distance(xy, self.segments)) < r + margin:
            return False
        bounds = self.world.bounds
        if bounds is not None:
            xmin, xmax, ymin, ymax = bounds
            if not (xmin + r <= xy[0] <= xmax - r and ymin + r <= xy[1] <= ymax - r):
                return False
        return True

    # ------------------------------------------------------------------ step
    def step(self, actions: NDArray) -> StepResult:
        """Advance every world by one control period.

        A world terminates at *team arrival* (``team_arrived``, maps with a goal only):
        the leader is within ``goal_radius`` of the goal, every follower is within
        :data:`ARRIVAL_SLOT_RADIUS` of its feasible slot and sees its leader (within
        sonar range, no wall in between); with ``terminate_on_arrival=False`` it steps
        on. ``goal_reached`` (the leader alone) does not end an episode. A new contact
        terminates with ``terminate_on_collision``; ``episode_cycles`` steps truncate.

        Args:
            actions: Normalized commands in [-1, 1] (already validated and clipped),
                shape (B, A, 2): ``(v / v_max, ω / ω_max)`` per agent.
        """
        cfg, rob = self.config, self.config.robot
        dt = cfg.dt
        cmd = np.empty((self.B, self.R, 2))
        scale = np.array([rob.v_max, rob.w_max])
        cmd[:, self.agent_robots] = actions * scale
        if self.driver is not None:
            t = (self.step_count - cfg.warmup_steps) * dt
            if self.leader_observes:  # its own sensors (the row written last step)
                v_l, w_l = self.driver(self._rows[:, 0].astype(np.float64), t)
            else:
                v_l, w_l = self.driver(np.concatenate([self.pose[:, 0], self.vel[:, 0]], -1), t)
            warm = self.step_count < cfg.warmup_steps
            cmd[:, 0, 0] = np.where(warm, WARMUP_COMMAND[0], v_l)
            cmd[:, 0, 1] = np.where(warm, WARMUP_COMMAND[1], w_l)
        all_ids = np.arange(self.B)
        noise = self._take_noise(all_ids)
        slip = noise[:, self._noise_slices["motion"]].reshape(self.B, self.R, 2)
        was_contact = self.contact.copy()
        self._kernels.move(
            self.pose,
            self.vel,
            self.acc,
            cmd,
            slip,
            self._limits,
            self._slip_std,
            dt,
            self.circles,
            self.segments,
            rob.radius,
            _COLLISION_PASSES,
            self.contact,
        )
        self.collisions += self.contact & ~was_contact
        self.step_count += 1
        if self.communicated:
            self._communicate(all_ids, noise, initial=False)
        self._sense(all_ids, noise)
        # rewards and episode ends
        rw = cfg.reward
        rate = np.sum((actions - self.prev_action) ** 2, axis=-1)
        self.prev_action = actions.copy()
        contact = self.contact[:, self.agent_robots].astype(float)
        rewards = -rw.w_collision * contact - rw.w_rate * rate
        err = self.err
        fol = slice(1, None) if self.leader_learns else slice(None)
        rewards[:, fol] -= (
            rw.w_d * err[..., 0] ** 2 + rw.w_beta * err[..., 1] ** 2 + rw.w_theta * err[..., 2] ** 2
        )
        dist = self._distance_to_goal()
        reached = dist < cfg.goal_radius if self.world.goal is not None else np.zeros(self.B, bool)
        if self.leader_learns:
            bonus = reached & ~self._bonus_paid  # once per episode
            rewards[:, 0] += rw.w_progress * (self._goal_dist - dist) + rw.goal_bonus * bonus
        self._bonus_paid |= reached
        self._goal_dist = dist
        self.goal_reached = reached
        # team arrival: the leader at the goal, every follower near its feasible slot and
        # seeing its leader (line of sight within sonar range)
        near = np.all(self.slot_error < ARRIVAL_SLOT_RADIUS, axis=1)
        self.team_arrived = reached & near & np.all(self.visible, axis=1)
        terminated = self.team_arrived & cfg.terminate_on_arrival
        if cfg.terminate_on_collision:
            terminated |= np.any(self.contact & ~was_contact, axis=1)
        truncated = self.step_count >= cfg.episode_cycles
        return StepResult(self._agent_rows(), rewards, terminated, truncated & ~terminated)

    # ------------------------------------------------------------------ sensing
    def _take_noise(self, ids: NDArray) -> NDArray:
        """One step of standard-normal noise for each world in ``ids``, shape (k, C)."""
        due = ids[self._noise_pos[ids] >= NOISE_BLOCK]  # each world once per NOISE_BLOCK steps
        if len(due) >= _THREADED_REFILL:
            # numpy's generators release the GIL while filling: one world per task, each
            # generator used by one thread at a time, so the draws do not depend on threads
            list(_refill_pool().map(self._refill, np.array_split(due, _pool_size())))
        elif len(due):
            self._refill(due)
        self._noise_pos[due] = 0
        out = self._noise_buf[ids, self._noise_pos[ids]].astype(np.float64)
        self._noise_pos[ids] += 1
        return out

    def _refill(self, worlds: NDArray) -> None:
        """Draw the next NOISE_BLOCK steps of noise of ``worlds`` from their generators."""
        for b in worlds:
            rng = self._noise_rng[b]
            assert rng is not None  # every world is reset before it steps
            rng.standard_normal(out=self._noise_buf[b], dtype=np.float32)

    def _true_state(self) -> NDArray:
        """``[x, y, θ, v, ω, a, α]`` of every robot, shape (B, R, 7)."""
        return np.concatenate([self.pose, self.vel, self.acc], axis=-1)

    def _distance_to_goal(self) -> NDArray:
        goal = self.world.goal
        if goal is None:
            return np.zeros(self.B)
        return np.hypot(goal[0] - self.pose[:, 0, 0], goal[1] - self.pose[:, 0, 1])

    def _communicate(self, ids: NDArray, noise: NDArray, *, initial: bool) -> None:
        """Broadcast channel: delayed, lossy, noisy copies of each follower's leader state."""
        c = self.config.comm
        true = self._true_state()[ids][:, self._leaders]  # (k, L, 7)
        depth = self._hist.shape[1]
        if initial:
            self._hist[ids] = true[:, None]
        else:  # every world steps together: one write position for all
            self._hist_pos = (self._hist_pos + 1) % depth
            self._hist[ids, self._hist_pos] = true
        oldest = (self._hist_pos + 1) % depth
        sent = self._hist[ids, oldest][:, self._leader_slot]  # (k, N, 7), `delay` steps old
        std = np.array([c.pos_std, c.pos_std, c.theta_std, c.v_std, c.w_std, c.acc_std, c.acc_std])
        msg = sent + std * noise[:, self._noise_slices["comm"]].reshape(len(ids), self.N, 7)
        msg[..., 2] = wrap_angle(msg[..., 2])
        if initial:
            self.received[ids] = msg
        else:
            lost = noise[:, self._noise_slices["drop"]] < self._drop_z  # P(lost) = dropout
            self.received[ids] = np.where(lost[..., None], self.received[ids], msg)

    def _sense(self, ids: NDArray, noise: NDArray) -> None:
        """Sonar, leader measurement, own pose: write the observations of worlds ``ids``."""
        cfg = self.config
        self._kernels.cast_sonar(
            self.pose,
            self.ray_xy,
            self.ray_angle,
            cfg.sonar.rays_per_cone,
            self.circles,
            self.segments,
            cfg.robot.radius,
            cfg.sonar.max_range,
            self.sonar,
        )
        self._kernels.leader_occluded(self.pose, self.leader_index, self.segments, self.occluded)
        self._kernels.write_observations(
            ids,
            self.pose,
            self.vel,
            self.sonar,
            self.occluded,
            self.leader_index,
            self.slots,
            self._goal,
            self.received,
            noise,
            self._noise_at,
            self._sensor_std,
            self._layout_at,
            self._first_row,
            cfg.sonar.min_range,
            cfg.sonar.max_range,
            self._rows,
        )
        if cfg.ego_obs:
            self._write_ego(ids)
        self.err = formation_errors(self.pose[:, self.leader_index], self.pose[:, 1:], self.slots)
        self.visible = (self.slots[:, 0] - self.err[..., 0] <= cfg.sonar.max_range) & ~self.occluded
        lead = self.pose[:, self.leader_index, :2]
        self.slot_xy, self.slot_found = feasible_slots(
            lead,
            slot_position(self.pose[:, self.leader_index], self.slots),
            self.segments,
            self.circles,
            self.world.bounds,
            cfg.robot.radius,
            rooms=self._rooms,
            doors=self.world.doors,
        )
        self.slot_error = np.hypot(*(self.pose[:, 1:, :2] - self.slot_xy).transpose(2, 0, 1))
        if not np.all(np.isfinite(self._rows[ids])):
            raise FloatingPointError(
                "the simulation produced a non-finite observation; this is a bug, please report it "
                "with the config and seed"
            )

    def _write_ego(self, ids: NDArray) -> None:
        """The egocentric fields of the followers of worlds ``ids``, from their own rows.

        The leader's pose relative to the follower, in the follower's frame: from the
        received state and the measured own pose (communicated), or the measurement
        itself (range r, bearing b, θ_l − θ_f: ``(r cos b, r sin b)``). The slot is then
        that position plus ``d^d (cos(Δθ + β^d), sin(Δθ + β^d))`` (zeros while a
        measured leader is not visible).
        """
        L = self.layout
        first = 1 - self._first_row  # the followers' rows (robots 1..N) in self._rows
        rows = np.arange(first, first + self.N)
        at = (ids[:, None], rows[None, :])
        obs = self._rows[at].astype(np.float64)  # (k, N, D)
        if self.communicated:
            own, lead = obs[..., L["pose"]], obs[..., L["leader_state"]]
            dx, dy = lead[..., 0] - own[..., 0], lead[..., 1] - own[..., 1]
            c, s = np.cos(own[..., 2]), np.sin(own[..., 2])
            rx, ry = c * dx + s * dy, -s * dx + c * dy
            rth = wrap_angle(lead[..., 2] - own[..., 2])
            seen = np.ones(rx.shape, dtype=bool)
            ego = np.stack([rx, ry, rth, lead[..., 3], lead[..., 4]], -1)
            self._rows[(*at, L["leader_ego"])] = ego
        else:
            m = obs[..., L["leader_measurement"]]
            rx, ry, rth = m[..., 0] * np.cos(m[..., 1]), m[..., 0] * np.sin(m[..., 1]), m[..., 2]
            seen = obs[..., L["leader_visible"]][..., 0] > 0.5
        d, beta = self.slots[:, 0], self.slots[:, 1]
        slot = np.stack([rx + d * np.cos(rth + beta), ry + d * np.sin(rth + beta)], -1)
        self._rows[(*at, L["slot_ego"])] = np.where(seen[..., None], slot, 0.0)

    # ------------------------------------------------------------------ truth
    def formation_error(self) -> NDArray:
        """True ``(e_d, e_β, e_θ)`` of every follower, shape (B, N, 3) [m, rad, rad]."""
        return self.err.copy()

    def _agent_rows(self) -> NDArray[np.float32]:
        """A copy of the agents' observation rows (not the scripted leader's own row).

        Sliced here, never kept as a view: a copied simulator (deepcopy, pickle) would
        keep a view as an array of its own, frozen.
        """
        return (self._rows[:, 1:] if self.leader_observes else self._rows).copy()

    def observations(self) -> NDArray[np.float32]:
        """A fresh copy of the current observations, shape (B, A, D)."""
        return self._agent_rows()

    def truth(self) -> dict[str, NDArray]:
        """Ground truth per agent for ``infos`` (fresh arrays, leading shape (B, A))."""
        st = self._true_state()
        err = np.zeros((self.B, self.R, 3))
        err[:, 1:] = self.err
        leader_state = np.zeros((self.B, self.R, 5))
        leader_state[:, 1:] = st[:, self.leader_index, :5]
        visible = np.zeros((self.B, self.R), dtype=bool)
        visible[:, 1:] = self.visible
        slot_xy = np.zeros((self.B, self.R, 2))
        slot_xy[:, 1:] = self.slot_xy
        slot_err = np.zeros((self.B, self.R))
        slot_err[:, 1:] = self.slot_error
        found = np.ones((self.B, self.R), dtype=bool)
        found[:, 1:] = self.slot_found
        a = self.agent_robots
        return {
            "pose": self.pose[:, a].copy(),
            "velocity": self.vel[:, a].copy(),
            "leader_state": leader_state[:, a],
            "formation_error": err[:, a],
            "collisions": self.collisions[:, a].copy(),
            "leader_visible": visible[:, a],
            "slot_position": slot_xy[:, a],
            "slot_error": slot_err[:, a],
            "slot_feasible": found[:, a],
        }

    def state(self) -> NDArray[np.float32]:
        """Global state: ``[x, y, θ, v, ω]`` of every robot, shape (B, R·5)."""
        return np.concatenate([self.pose, self.vel], axis=-1).reshape(self.B, -1).astype(np.float32)
