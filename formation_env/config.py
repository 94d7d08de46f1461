"""Configuration of the formation environment: frozen, keyword-only, validated dataclasses.

Every tunable lives here. Invalid values raise ``ValueError`` at construction, naming
the field, what is allowed and what was given. Every number is finite and at most
:data:`MAX_VALUE` (so float32 observations and squared errors cannot overflow; a
reward is always finite), every count at most :data:`MAX_COUNT`; ``-0.0`` reads as
``0.0``; a flag is a ``bool`` (or ``numpy.bool_``), not any truthy value. Build a config with
``FormationConfig(**fields)`` or let :func:`formation_env.parallel_env` do it from
keyword overrides (``dataclasses.replace``, so a misspelt keyword fails loudly).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_env.checks import MAX_COUNT, MAX_VALUE
from formation_env.checks import count as _count
from formation_env.checks import finite as _finite
from formation_env.checks import flag as _flag
from formation_env.checks import positive as _positive
from formation_env.formations import SHAPES, formation_slots
from formation_env.kernels import MAX_SUBSTEPS, SUBSTEP_FRACTION
from formation_env.kinematics import wrap_angle
from formation_env.profiles import PROFILES
from formation_env.registry import LEADERS, expert_names, leader_names, unknown_expert_message
from formation_env.robot import RobotConfig
from formation_env.world import WorldMap, check_map_name, load_map

__all__ = [
    "MAX_COUNT",
    "MAX_VALUE",
    "MIN_DT",
    "CommConfig",
    "FormationConfig",
    "MotionNoise",
    "RewardConfig",
    "RobotConfig",
    "SensorNoise",
    "SonarConfig",
]

LEADER_INFO = ("measured", "communicated")
#: Shortest control period a config takes [s] (1 kHz; the P3AT's loop runs at 10 Hz).
#: Experts differentiate observations over dt: far shorter periods overflow them.
MIN_DT = 1e-3
#: Largest communication delay [steps]; the channel keeps this many past states per world.
MAX_DELAY = 1000
#: Largest number of rays per sonar cone.
MAX_RAYS_PER_CONE = 1000
#: Largest number of followers (collisions cost R² per world and pass).
MAX_FOLLOWERS = 1000
#: Largest ``spawn_max_tries`` (a reset that fails tries this many draws per place).
MAX_SPAWN_TRIES = 10_000
#: Slip draws beyond this many standard deviations are not sub-stepped for (see
#: :func:`formation_env.kernels.move`, whose swept test still stops them at walls).
SLIP_SIGMAS = 4.0


@dataclass(frozen=True, kw_only=True)
class SonarConfig:
    """The 16-sonar ring (thesis Sec. 3.1.1: 8 front, 8 rear, 0.15–7 m): cones sampled by
    rays, nearest hit wins."""

    cone_width: float = math.radians(15.0)  # full width [rad], at most 2π
    rays_per_cone: int = 3
    min_range: float = 0.15  # [m]
    max_range: float = 7.0  # [m], also "no echo"

    def __post_init__(self) -> None:
        _positive(self, "min_range", "max_range")
        _positive(self, "cone_width", allow_zero=True)
        if self.cone_width > 2 * math.pi:
            raise ValueError(
                f"SonarConfig.cone_width must be <= 2π (a full turn) [rad], got {self.cone_width!r}"
            )
        _count(self, "rays_per_cone", 1, MAX_RAYS_PER_CONE)
        if self.max_range <= self.min_range:
            raise ValueError(
                f"SonarConfig.max_range must be > min_range [m], got {self.max_range!r}"
            )


@dataclass(frozen=True, kw_only=True)
class MotionNoise:
    """Wheel slip: Gaussian noise on the applied (v, ω)."""

    v_std: float = 0.01  # [m/s]
    w_std: float = math.radians(0.5)  # [rad/s]

    def __post_init__(self) -> None:
        _positive(self, "v_std", "w_std", allow_zero=True)


@dataclass(frozen=True, kw_only=True)
class SensorNoise:
    """Sensor noise: sonar, leader measurement (Sec. 4.3), own pose."""

    sonar_std: float = 0.01  # [m], plus sonar_rel_std of the range
    sonar_rel_std: float = 0.01  # [-]
    range_std: float = 0.1  # leader range [m]
    bearing_std: float = math.radians(5.0)  # [rad]
    orientation_std: float = math.radians(5.0)  # relative orientation [rad]
    pose_xy_std: float = 0.02  # own position [m]
    pose_theta_std: float = math.radians(1.0)  # own heading [rad]

    def __post_init__(self) -> None:
        _positive(self, *(f.name for f in fields(self)), allow_zero=True)


@dataclass(frozen=True, kw_only=True)
class CommConfig:
    """Broadcast channel of ``leader_info="communicated"`` (thesis Sec. 1.2.4).

    Each follower receives its leader's (x, y, θ, v, ω, a, α) ``delay`` steps late; a
    message is lost with probability ``dropout`` (the follower keeps the last one it got);
    every received component gets Gaussian noise.
    """

    delay: int = 0  # [steps]
    dropout: float = 0.0  # probability in [0, 1)
    pos_std: float = 0.0  # [m]
    theta_std: float = 0.0  # [rad]
    v_std: float = 0.0  # [m/s]
    w_std: float = 0.0  # [rad/s]
    acc_std: float = 0.0  # on a [m/s²] and α [rad/s²]

    def __post_init__(self) -> None:
        if not isinstance(self.delay, int) or isinstance(self.delay, bool) or self.delay < 0:
            raise ValueError(f"CommConfig.delay must be an int >= 0 [steps], got {self.delay!r}")
        if self.delay > MAX_DELAY:
            raise ValueError(f"CommConfig.delay must be <= {MAX_DELAY} [steps], got {self.delay!r}")
        if not (_finite(self.dropout) and 0.0 <= self.dropout < 1.0):
            raise ValueError(f"CommConfig.dropout must be in [0, 1), got {self.dropout!r}")
        _positive(self, "pos_std", "theta_std", "v_std", "w_std", "acc_std", allow_zero=True)


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Reward weights. Per step and agent (followers)::

        r = −(w_d e_d² + w_beta e_β² + w_theta e_θ²) − w_collision·[in contact]
            − w_rate ‖a_t − a_{t−1}‖²

    with e in [m, rad] and a the normalized action. A learning leader gets
    ``w_progress`` × (metres gained toward the goal this step) minus the same collision
    and rate terms, and ``goal_bonus`` once per episode, on the first step it is
    within ``goal_radius`` of the goal. Every weight is at most :data:`MAX_VALUE`, and
    so is every other number of a config: a reward is always finite, never −inf or NaN.
    """

    w_d: float = 1.0
    w_beta: float = 0.25
    w_theta: float = 0.05
    w_collision: float = 1.0
    w_rate: float = 0.01
    w_progress: float = 1.0
    goal_bonus: float = 10.0

    def __post_init__(self) -> None:
        _positive(self, *(f.name for f in fields(self)), allow_zero=True)


def _brief(value: object, width: int = 120) -> str:
    """``repr(value)``, cut to ``width`` characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _more(bad: NDArray[np.bool_]) -> str:
    n = int(bad.sum())
    return f" ({n} bad slots in all)" if n > 1 else ""


def _leader_name(leader: object) -> str:
    return leader if isinstance(leader, str) else getattr(leader, "__name__", type(leader).__name__)


@dataclass(frozen=True, kw_only=True)
class FormationConfig:
    """Everything that defines a formation scenario.

    Attributes:
        scenario: Map name, one of ``open``, ``obstacles``, ``corridor``, ``office``, or
            a procedural office ``office_random:<seed>`` (:mod:`formation_env.layouts`).
        formation: A shape name (``table3_1``, ``line``, ``column``, ``wedge``,
            ``diamond``, ``triangle``), a sequence of ``(d, beta)`` or
            ``(d, beta, theta)`` slots [m, rad], or None for the map's default.
        n_followers: Number of followers; None: 5 for a shape name (at most 5 for
            ``table3_1``), the slot count for a list.
        spacing: Grid spacing of the generated shapes [m].
        leader_ids: Leader of each follower for hierarchies (Sec. 2.2.4): 0 is the
            leader robot, k is ``follower_{k-1}``; None: everyone follows the leader.
        leader: A profile name (``vc_wc``, ``vd_wc``, ``vc_wd``, ``vd_wd``, ``mix``,
            ``random``, ``route``, ``stop``, ``table3_2``), a registered leader name (``des``: the
            Chapter 5 planner and DES supervisor; see
            :func:`formation_env.registry.register_leader`), ``"agent"`` (the leader
            learns as ``leader_0``), a batched callable
            ``(leader_state (B, 5), t (B,)) -> (v, omega)``, or None for the map's default.
        leader_info: ``"measured"`` (sensors only) or ``"communicated"`` (adds the
            broadcast leader state, see :class:`CommConfig`).
        ego_obs: Append the egocentric fields ``slot_ego`` (the own slot in the
            follower's frame) and, with a communicated leader, ``leader_ego`` (the
            received leader state in the follower's frame) to the observation, after
            every other field (see ``FormationEnv``'s Observation Space). Off by
            default: the layout of older models is unchanged.
        dt: Control period [s], at least :data:`MIN_DT` (1 ms). A robot may move at most
            ``MAX_SUBSTEPS × SUBSTEP_FRACTION × robot.radius`` (9.6 m for the P3AT) in one
            period at ``robot.v_max`` plus 4 ``motion_noise.v_std``: the simulator
            sub-steps longer moves so that nothing passes through walls
            (:func:`formation_env.kernels.move`).
        max_cycles: Steps per episode before truncation; None: the map's
            ``default_max_cycles`` (1500 on ``office`` and ``obstacles``, 150 s at the
            default dt; 1000 elsewhere). :attr:`episode_cycles` is the value in force.
        warmup_steps: Steps at v = 0.3 m/s, ω = 0.05 rad/s before the leader's profile
            starts (the thesis's t_p phase); profile time t counts from its end.
        motion_noise: :class:`MotionNoise`, True for the defaults, False for none.
        sensor_noise: :class:`SensorNoise`, True for the defaults, False for none.
        spawn_xy_std: Std of the followers' start offset from their slots [m].
        spawn_theta_std: Std of the followers' start heading offset [rad].
        spawn_max_tries: Draws allowed to place the robots without overlap.
        goal_radius: The leader reaches the goal within this distance [m].
        terminate_on_collision: End the episode when any robot collides.
        terminate_on_arrival: End the episode at team arrival in maps with a goal
            (see ``FormationEnv``'s Episode End). False keeps stepping after the team
            arrived, e.g. to check that it settles, until ``max_cycles``.
        expert: Name of a registered expert policy (:mod:`formation_env.registry`;
            ``import controllers`` or the installed entry points register the thesis's
            controllers and ``des``) whose action is put in
            ``infos[agent]["expert_action"]`` (``infos["expert_action"]`` in the vector
            env); None for none.
        robot, sonar, comm, reward: Sub-configs.
    """

    scenario: str = "open"
    formation: str | Sequence[Sequence[float]] | None = None
    n_followers: int | None = None
    spacing: float = 1.0  # [m]
    leader_ids: Sequence[int] | None = None
    leader: str | Callable[..., Any] | None = None
    leader_info: str = "measured"
    ego_obs: bool = False
    dt: float = 0.1  # [s]
    max_cycles: int | None = None
    warmup_steps: int = 0
    motion_noise: MotionNoise | bool = True
    sensor_noise: SensorNoise | bool = True
    spawn_xy_std: float = 0.3  # [m]
    spawn_theta_std: float = 0.2  # [rad]
    spawn_max_tries: int = 200
    goal_radius: float = 0.5  # [m]
    terminate_on_collision: bool = False
    terminate_on_arrival: bool = True
    expert: str | None = None
    robot: RobotConfig = field(default_factory=RobotConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    comm: CommConfig = field(default_factory=CommConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        check_map_name(self.scenario)
        if not isinstance(self.leader_info, str) or self.leader_info not in LEADER_INFO:
            raise ValueError(
                f"FormationConfig.leader_info must be one of {LEADER_INFO}, "
                f"got {self.leader_info!r}"
            )
        leader = self.leader
        if leader is None and self.world.default_leader not in leader_names():
            field = f"FormationConfig.leader (map {self.scenario!r}'s default_leader)"
            raise ValueError(
                LEADERS.unknown_message(field, self.world.default_leader, before=PROFILES)
            )
        if isinstance(leader, str):
            if leader not in leader_names():
                raise ValueError(
                    LEADERS.unknown_message(
                        "FormationConfig.leader",
                        leader,
                        before=PROFILES,
                        after=", 'agent' or a callable",
                    )
                )
        elif leader is not None and not callable(leader):
            raise ValueError(
                "FormationConfig.leader must be a profile name, 'agent' or a callable, "
                f"got {leader!r}"
            )
        _positive(self, "dt", "spacing", "goal_radius")
        if self.dt < MIN_DT:
            raise ValueError(f"FormationConfig.dt must be >= {MIN_DT:g} [s], got {self.dt!r}")
        _positive(self, "spawn_xy_std", "spawn_theta_std", allow_zero=True)
        if self.max_cycles is not None:
            _count(self, "max_cycles", 1)
        _count(self, "spawn_max_tries", 1, MAX_SPAWN_TRIES)
        _flag(self, "terminate_on_arrival")
        _flag(self, "ego_obs")
        _count(self, "warmup_steps", 0)
        if self.n_followers is not None and (
            not isinstance(self.n_followers, int)
            or isinstance(self.n_followers, bool)
            or self.n_followers < 1
        ):
            raise ValueError(
                f"FormationConfig.n_followers must be an int >= 1 or None, got {self.n_followers!r}"
            )
        if self.n_followers is not None and self.n_followers > MAX_FOLLOWERS:
            raise ValueError(
                f"FormationConfig.n_followers must be <= {MAX_FOLLOWERS}, got {self.n_followers!r}"
            )
        noise: tuple[tuple[str, type], ...] = (
            ("motion_noise", MotionNoise),
            ("sensor_noise", SensorNoise),
        )
        for name, cls in noise:
            _flag(self, name, cls)
        _flag(self, "terminate_on_collision")
        subs: tuple[tuple[str, type], ...] = (
            ("robot", RobotConfig),
            ("sonar", SonarConfig),
            ("comm", CommConfig),
            ("reward", RewardConfig),
        )
        for name, cls in subs:
            if not isinstance(getattr(self, name), cls):
                raise ValueError(
                    f"FormationConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}"
                )
        if self.expert is not None and not isinstance(self.expert, str):
            raise ValueError(
                f"FormationConfig.expert must be a name or None (one of {expert_names()}), "
                f"got {self.expert!r}"
            )
        if self.expert is not None and self.expert not in expert_names():
            raise ValueError(
                unknown_expert_message("FormationConfig.expert", self.expert, none_ok=True)
            )
        slots = self.slots  # validates formation and n_followers
        self._check_slots(slots)
        self._check_leader_ids(len(slots))
        self._check_step_length()

    # ------------------------------------------------------------------ derived
    @cached_property
    def world(self) -> WorldMap:
        """The scenario's map."""
        return load_map(self.scenario)

    @property
    def leader_policy(self) -> str | Callable[..., Any]:
        """The leader policy in force (the map's default when ``leader`` is None)."""
        return self.leader if self.leader is not None else self.world.default_leader

    @property
    def episode_cycles(self) -> int:
        """Steps per episode in force: ``max_cycles``, or the map's default when None."""
        return self.world.default_max_cycles if self.max_cycles is None else self.max_cycles

    @property
    def leader_learns(self) -> bool:
        """True when the leader is the learning agent ``leader_0``."""
        return self.leader_policy == "agent"

    @cached_property
    def slots(self) -> NDArray[np.float64]:
        """Desired slots ``(d^d, β^d, θ^d)`` of every follower, shape (N, 3), angles in [-π, π]."""
        formation = self.formation if self.formation is not None else self.world.default_formation
        if isinstance(formation, str):
            if formation not in SHAPES:
                raise ValueError(
                    f"FormationConfig.formation must be one of {SHAPES} or a list of (d, beta) "
                    f"slots, got {_brief(formation)}"
                )
            n = 5 if self.n_followers is None else self.n_followers
            return formation_slots(formation, n, self.spacing)
        try:
            arr = np.array(formation, dtype=float)
        except (TypeError, ValueError, OverflowError):
            arr = np.empty(0)
        if arr.ndim != 2 or arr.shape[1] not in (2, 3) or len(arr) == 0:
            raise ValueError(
                "FormationConfig.formation must be a shape name or a non-empty list of (d, beta) "
                f"or (d, beta, theta) slots, got {_brief(formation)}"
            )
        if len(arr) > MAX_FOLLOWERS:
            raise ValueError(
                f"FormationConfig.formation must have at most {MAX_FOLLOWERS} slots, got {len(arr)}"
            )
        if self.n_followers is not None and self.n_followers != len(arr):
            raise ValueError(
                f"FormationConfig.n_followers must equal the number of slots ({len(arr)}) "
                f"when formation is a list, got {self.n_followers!r}"
            )
        if arr.shape[1] == 2:
            arr = np.concatenate([arr, np.zeros((len(arr), 1))], axis=1)
        ang = arr[:, 1:]
        outside = (ang > np.pi) | (ang < -np.pi)  # angles in [-π, π] are kept bit for bit
        arr[:, 1:] = np.where(outside, wrap_angle(ang), ang)
        return arr

    @property
    def n_robots(self) -> int:
        """Leader plus followers."""
        return len(self.slots) + 1

    @property
    def leader_index(self) -> NDArray[np.int64]:
        """Robot index (0 = leader) of each follower's leader, shape (N,)."""
        n = len(self.slots)
        return (
            np.zeros(n, dtype=np.int64)
            if self.leader_ids is None
            else np.asarray(self.leader_ids, dtype=np.int64)
        )

    @property
    def motion(self) -> MotionNoise:
        """Motion noise in force (zeros when switched off)."""
        m = self.motion_noise
        return (
            m
            if isinstance(m, MotionNoise)
            else MotionNoise()
            if m
            else MotionNoise(v_std=0.0, w_std=0.0)
        )

    @property
    def sensor(self) -> SensorNoise:
        """Sensor noise in force (zeros when switched off)."""
        s = self.sensor_noise
        if isinstance(s, SensorNoise):
            return s
        if s:
            return SensorNoise()
        return SensorNoise(**{f.name: 0.0 for f in fields(SensorNoise)})

    def describe(self) -> str:
        """One line naming the scenario, for logs and plots."""
        return (
            f"{self.scenario}/{self.formation or self.world.default_formation}"
            f"/{_leader_name(self.leader_policy)}/{len(self.slots)} followers"
        )

    # ------------------------------------------------------------------ checks
    def _check_slots(self, slots: NDArray) -> None:
        bad = ~np.all(np.isfinite(slots), axis=1) | ~(slots[:, 0] > 0)
        if bad.any():
            k = int(np.argmax(bad))  # the first bad slot: a message of one line at any size
            raise ValueError(
                "FormationConfig.formation slots need finite values and d > 0 [m], "
                f"got slot {k} = {slots[k].tolist()}{_more(bad)}"
            )
        bad = slots[:, 0] > MAX_VALUE
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"FormationConfig.formation slots need d <= {MAX_VALUE:g} [m], "
                f"got d = {float(slots[k, 0])!r} in slot {k}{_more(bad)}"
            )
        if self.leader_ids is not None:
            return  # slots of a hierarchy are relative to different leaders
        xy = np.stack([slots[:, 0] * np.cos(slots[:, 1]), slots[:, 0] * np.sin(slots[:, 1])], -1)
        pts = np.concatenate([np.zeros((1, 2)), xy])
        gap = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(gap, np.inf)
        min_gap = 2 * self.robot.radius
        if gap.min() < min_gap:
            i, j = np.unravel_index(np.argmin(gap), gap.shape)
            shape = self.formation if self.formation is not None else self.world.default_formation
            hint = (
                f"; the {shape!r} shape at spacing={self.spacing!r} m is too tight"
                if isinstance(shape, str)
                else ""
            )
            raise ValueError(
                f"FormationConfig.formation has overlapping slots: robots {i} and {j} would be "
                f"{gap[i, j]:.3f} m apart, at least {min_gap:.2f} m (2 x robot radius) is "
                f"needed{hint}"
            )

    def _check_step_length(self) -> None:
        """A period's move must fit the simulator's sub-steps (continuous collision)."""
        rob, slip = self.robot, self.motion.v_std
        travel = (rob.v_max + SLIP_SIGMAS * slip) * self.dt
        most = MAX_SUBSTEPS * SUBSTEP_FRACTION * rob.radius
        if travel > most:
            raise ValueError(
                f"FormationConfig.dt: a robot can move (robot.v_max + {SLIP_SIGMAS:g} "
                f"motion_noise.v_std) x dt = {travel:.4g} m in one step, more than the "
                f"simulator resolves without tunnelling ({MAX_SUBSTEPS} sub-steps of "
                f"robot.radius/{1 / SUBSTEP_FRACTION:g} = {most:.4g} m); lower dt, "
                f"robot.v_max or motion_noise.v_std, or raise robot.radius"
            )

    def _check_leader_ids(self, n: int) -> None:
        if self.leader_ids is None:
            return
        try:
            ids = list(self.leader_ids)
        except TypeError:  # not a sequence
            ids = []
        if len(ids) != n or not all(isinstance(i, (int, np.integer)) for i in ids):
            raise ValueError(
                f"FormationConfig.leader_ids must be {n} ints (one per follower), "
                f"got {_brief(self.leader_ids)}"
            )
        for k, lid in enumerate(ids):
            # a follower's leader must come before it, so the hierarchy is a tree rooted at 0
            if not 0 <= lid <= k:
                raise ValueError(
                    f"FormationConfig.leader_ids[{k}] must be in [0, {k}] (0 = leader, j = "
                    f"follower_{{j-1}}, earlier followers only), got {lid!r}"
                )

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names accepted as keyword overrides."""
        return tuple(f.name for f in fields(cls))
