"""Expert policies: the formation controllers driving env agents from their observations.

``expert_policy(name, env, **gains)`` wraps a controller of :data:`controllers.CONTROLLERS`
for a :class:`formation_env.env.FormationEnv` (observation dict → action dict) or a
:class:`formation_env.vector.FormationVectorEnv` (:meth:`ExpertPolicy.act_batch`,
obs (B, A, D) → actions (B, A, 2)). Fields are read by name through ``env.obs_layout``.

Where the leader's state comes from, in order of preference:

* ``leader_estimate`` (x, y, θ, v, ω), added by the estimator wrappers; with its
  ``leader_estimate_var``, the leader's ω is fed forward shrunk by the Wiener-like gain
  ``k = ω̂² / (ω̂² + c σ_ω²)`` (:data:`FEEDFORWARD_SHRINKAGE` c): softer where the
  filter is unsure of the turn rate, none for a leader lost for long (σ² saturates);
* ``leader_state`` (x, y, θ, v, ω, a, α), with ``leader_info="communicated"``;
* otherwise the measurement (range, bearing, θ_l − θ_f) and the follower's own
  measured pose give the leader's pose, and a unicycle α-β tracker
  (:class:`LeaderTracker`) differentiates it into (v, ω). While the leader is not
  visible the tracker predicts it forward with its last velocities. A follower that
  has not seen its leader since the last reset has no estimate of it: its action is
  (0, 0), it holds still, and the dynamic laws' extension ξ restarts from the applied
  speed at the first sighting. A non-finite ``leader_measurement`` counts as "not
  measured this step" (a sensor dropout); the tracker predicts through it.

Every other field an expert reads (``pose``, ``velocity``, ``slot``, and
``leader_state`` / ``leader_estimate`` when used) must be finite: NaN or inf raises
``ValueError`` naming the agent (and the world in :meth:`ExpertPolicy.act_batch`) and
the field, before any state of the expert changes, so the next valid observation is
acted on as if the bad one had not come.

Leader accelerations not supplied by a field are taken as zero (the thesis's ω^f = ω_l
regime). Actions are ``(v / v_max, ω / ω_max)`` after the curvature-keeping scaling of
Sec. 3.1.1, clipped to [-1, 1], float32. The leader agent (``leader="agent"``) gets no
expert action.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.approx_linearization import ApproxLinearization, ApproxLinearizationGains
from controllers.dynamic_fl import DynamicFL, DynamicFLGains
from controllers.hybrid import BlendedHybrid, BlendedHybridGains, ThesisHybrid, ThesisHybridGains
from controllers.lyapunov import Lyapunov, LyapunovGains
from controllers.state import PairState, pair_state
from controllers.static_fl import StaticFL, StaticFLGains
from formation_env.kinematics import scale_velocity, unicycle_step, wrap_angle
from formation_env.leader_state import OMEGA, POSE, VELOCITY, V, leader_pose_from_measurement
from formation_env.registry import make_expert
from formation_env.robot import RobotConfig

__all__ = [
    "EXPERTS",
    "EXPERT_NAMES",
    "FEEDFORWARD_SHRINKAGE",
    "ExpertPolicy",
    "LeaderTracker",
    "LeaderTrackerGains",
    "expert_policy",
]

#: Expert names → (controller class, gains class).
EXPERTS: dict[str, tuple[type, type]] = {
    "approx_linearization": (ApproxLinearization, ApproxLinearizationGains),
    "lyapunov": (Lyapunov, LyapunovGains),
    "static_fl": (StaticFL, StaticFLGains),
    "dynamic_fl": (DynamicFL, DynamicFLGains),
    "hybrid": (ThesisHybrid, ThesisHybridGains),
    "blended_hybrid": (BlendedHybrid, BlendedHybridGains),
}
#: c of the ω feed-forward gain ``k = ω̂² / (ω̂² + c σ_ω²)`` for an estimated leader
#: (``leader_estimate`` with ``leader_estimate_var``). On Tables 4.1–4.4's closed loops
#: (``python -m baselines.estimators``, the IMM) c = 4 lowers the hybrid's e_d most
#: (the feedback corrects a turn rate fed forward too small more cheaply than the noise
#: of one fed forward in full); 0 feeds ω̂ forward unchanged.
FEEDFORWARD_SHRINKAGE = 4.0
#: Every name :func:`expert_policy` accepts: the formation controllers and ``"des"``
#: (the Chapter 5 DES-supervised followers, :mod:`controllers.navigation.follower`).
EXPERT_NAMES: tuple[str, ...] = (*EXPERTS, "des")


@dataclass(frozen=True, kw_only=True)
class LeaderTrackerGains:
    """Gains of the α-β tracker of the measured leader.

    Attributes:
        alpha: Pose correction gain in (0, 1].
        beta: Velocity correction gain in (0, 1) (per step, scaled by 1/dt).
    """

    alpha: float = 0.2
    beta: float = 0.02

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"LeaderTrackerGains.alpha must be in (0, 1], got {self.alpha!r}")
        if not 0.0 < self.beta < 1.0:
            raise ValueError(f"LeaderTrackerGains.beta must be in (0, 1), got {self.beta!r}")


class LeaderTracker:
    """Unicycle α-β tracker: leader pose measurements → smoothed pose and (v, ω).

    Predict with ``unicycle_step``; the residual ``r = z − pred`` (heading wrapped) is
    split into the along-track part r_a (leader frame) and the heading part r_θ::

        pose += α r,   v += β r_a / dt,   ω += β r_θ / dt

    Holds one state per follower of the batch; the first measurement initializes it
    with (v, ω) = 0. Missing measurements (``visible`` False, or a non-finite ``z``)
    only predict, so one bad measurement cannot poison the state. :attr:`seen` tells
    which entries have had a measurement since the last reset; the pose returned for
    the others is a placeholder (the ``z`` given on the first call), not an estimate.

    Args:
        dt: Step [s].
        gains: Tracker gains.
    """

    def __init__(self, dt: float, gains: LeaderTrackerGains | None = None) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 [s], got {dt!r}")
        self.dt = dt
        self.gains = LeaderTrackerGains() if gains is None else gains
        self.pose: NDArray[np.float64] | None = None
        self.vel: NDArray[np.float64] | None = None
        self.seen: NDArray[np.bool_] | None = None

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Forget everything, or only the entries where ``mask`` (shape (...)) is True."""
        if mask is None or self.seen is None:
            self.pose = self.vel = self.seen = None
        else:
            self.seen = self.seen & ~mask

    def update(self, z: NDArray, visible: NDArray) -> tuple[NDArray, NDArray]:
        """Fold in one step of measured leader poses.

        Args:
            z: Measured leader poses [x, y, theta], shape (..., 3); rows with NaN or
                inf count as not measured.
            visible: Measurement valid, shape (...).

        Returns:
            ``(pose (..., 3), vel (..., 2))`` of the tracked leader, finite.
        """
        z = np.asarray(z, dtype=float)
        measured = np.isfinite(z).all(axis=-1)
        visible = np.asarray(visible, dtype=bool) & measured
        if not measured.all():  # a dropout: keep the arithmetic finite, predict only
            z = np.where(measured[..., None], z, 0.0)
        if self.pose is None or self.pose.shape != z.shape:
            self.pose = z.copy()
            self.vel = np.zeros((*z.shape[:-1], 2))
            self.seen = visible.copy()
            return self.pose.copy(), self.vel.copy()
        assert self.vel is not None and self.seen is not None
        g, dt = self.gains, self.dt
        pred = unicycle_step(self.pose, self.vel[..., 0], self.vel[..., 1], dt)
        r = z - pred
        r[..., 2] = wrap_angle(r[..., 2])
        r_a = r[..., 0] * np.cos(pred[..., 2]) + r[..., 1] * np.sin(pred[..., 2])
        upd = pred + g.alpha * r
        upd[..., 2] = wrap_angle(upd[..., 2])
        vel = self.vel + (g.beta / dt) * np.stack([r_a, r[..., 2]], -1)
        fresh = visible & ~self.seen  # first sighting: start from the measurement
        use = visible[..., None]
        self.pose = np.where(fresh[..., None], z, np.where(use, upd, pred))
        self.vel = np.where(fresh[..., None], 0.0, np.where(use, vel, self.vel))
        self.seen = self.seen | visible
        return self.pose.copy(), self.vel.copy()


class ExpertPolicy:
    """A formation controller acting on env observations.

    A follower without a leader estimate yet (measured leader, not seen since the last
    reset) gets the action (0, 0) and its controller state is forgotten (see the
    module docstring); NaN/inf in the fields the expert reads raise ``ValueError``.

    Args:
        controller: A controller instance (``reset()``, ``__call__(state, dt)``).
        obs_layout: Field name → slice of the observation vector.
        agents: Agent names in observation-row order.
        limits: Robot limits used for scaling and normalization.
        dt: Control period [s].
        tracker_gains: Gains of the measured-leader tracker.
        feedforward_shrinkage: c of the estimated leader's ω feed-forward gain
            (:data:`FEEDFORWARD_SHRINKAGE`); 0: ω̂ unchanged.

    Raises:
        ValueError: If a field is missing or ``feedforward_shrinkage`` is not finite ≥ 0.
    """

    def __init__(
        self,
        controller: Any,
        obs_layout: Mapping[str, slice],
        agents: list[str],
        limits: RobotConfig,
        dt: float,
        tracker_gains: LeaderTrackerGains | None = None,
        feedforward_shrinkage: float = FEEDFORWARD_SHRINKAGE,
    ) -> None:
        c = feedforward_shrinkage
        if isinstance(c, bool) or not (isinstance(c, (int, float)) and np.isfinite(c) and c >= 0):
            raise ValueError(f"feedforward_shrinkage must be a finite float >= 0, got {c!r}")
        self.feedforward_shrinkage = float(c)
        for name in ("leader_measurement", "leader_visible", "pose", "velocity", "slot"):
            if name not in obs_layout:
                raise ValueError(
                    f"obs_layout lacks the field {name!r}; it has {sorted(obs_layout)}"
                )
        self.controller = controller
        self.layout = dict(obs_layout)
        self.obs_dim = max(s.stop for s in self.layout.values())
        self.agents = list(agents)
        self.followers = [a for a in self.agents if a.startswith("follower_")]
        self.rows = np.array([self.agents.index(a) for a in self.followers], dtype=np.int64)
        self.limits = limits
        self.dt = dt
        self.tracker = LeaderTracker(dt, tracker_gains)
        if "leader_estimate" in self.layout:
            self.leader_source = "leader_estimate"
        elif "leader_state" in self.layout:
            self.leader_source = "leader_state"
        else:
            self.leader_source = "leader_measurement"

    def reset(self) -> None:
        """Forget the controller's and the tracker's state (call at each env reset)."""
        self.controller.reset()
        self.tracker.reset()

    def _check_finite(self, rows: NDArray) -> None:
        """Raise ``ValueError`` naming the agent and field of the first non-finite input."""
        fields: tuple[str, ...] = ("pose", "velocity", "slot")
        if self.leader_source != "leader_measurement":
            fields = (*fields, self.leader_source)
        for field in fields:
            values = rows[..., self.layout[field]]
            bad = ~np.isfinite(values).all(axis=-1)  # (..., N)
            if bad.any():
                idx = tuple(int(i) for i in np.argwhere(bad)[0])
                k = idx[-1]
                agent = self.followers[k] if rows.shape[-2] == len(self.followers) else f"row {k}"
                world = f" in world {idx[0]}" if len(idx) == 2 else ""
                raise ValueError(
                    f"observation of {agent!r}{world}: field {field!r} must be finite, "
                    f"got {values[idx].tolist()}"
                )

    def pair_state(self, rows: NDArray) -> PairState:
        """The controller input from follower observation rows, shape (..., N, D).

        Folds the rows' leader measurements into the tracker (measured leader). Rows of
        followers that have not seen their leader yet get the tracker's placeholder
        (see :class:`LeaderTracker`); :meth:`waiting` names them.

        Raises:
            ValueError: If ``pose``, ``velocity``, ``slot`` or the leader-state field
                used holds NaN or inf (nothing is updated then).
        """
        L = self.layout
        rows = np.asarray(rows, dtype=float)
        self._check_finite(rows)
        own = rows[..., L["pose"]]
        if self.leader_source == "leader_estimate":
            est = rows[..., L["leader_estimate"]]
            lp, lv, la = est[..., POSE], est[..., VELOCITY].copy(), np.zeros((*est.shape[:-1], 2))
            c = self.feedforward_shrinkage
            if c > 0.0 and "leader_estimate_var" in L:
                w, var = est[..., OMEGA], rows[..., L["leader_estimate_var"]][..., OMEGA]
                num, den = w * w, w * w + c * var
                k = np.divide(num, den, out=np.ones_like(num), where=den > 0.0)
                lv[..., OMEGA - V] = w * k  # softer feed-forward where ω is uncertain
        elif self.leader_source == "leader_state":
            st = rows[..., L["leader_state"]]
            lp, lv, la = st[..., :3], st[..., 3:5], st[..., 5:7]
        else:
            m = rows[..., L["leader_measurement"]]
            measured = np.isfinite(m).all(axis=-1)  # NaN/inf: not measured this step
            visible = (rows[..., L["leader_visible"]][..., 0] > 0.5) & measured
            if not measured.all():
                m = np.where(measured[..., None], m, 0.0)
            lp, lv = self.tracker.update(leader_pose_from_measurement(m, own), visible)
            la = np.zeros_like(lv)
        return pair_state(
            lp, lv, own, rows[..., L["slot"]], leader_acc=la, follower_vel=rows[..., L["velocity"]]
        )

    def waiting(self) -> NDArray[np.bool_] | None:
        """Followers with no leader estimate yet, shape (..., N), after :meth:`pair_state`;
        None when the leader comes from a ``leader_state``/``leader_estimate`` field."""
        if self.leader_source != "leader_measurement" or self.tracker.seen is None:
            return None
        return ~self.tracker.seen

    def _act(self, rows: NDArray) -> NDArray:
        lim = self.limits
        v, w = self.controller(self.pair_state(rows), self.dt)
        v, w = scale_velocity(v, w, lim.v_max, lim.w_max)
        act = np.clip(np.stack([v / lim.v_max, w / lim.w_max], -1), -1.0, 1.0).astype(np.float32)
        waiting = self.waiting()
        if waiting is not None and waiting.any():
            act[waiting] = 0.0  # no leader estimate yet: hold still
            self.controller.reset(waiting)  # ξ restarts from the applied speed when seen
        return act

    def __call__(self, obs: Mapping[str, NDArray]) -> dict[str, NDArray[np.float32]]:
        """Actions of the followers of one env: {agent: (2,) float32 in [-1, 1]}.

        Raises:
            ValueError: If a follower's observation is missing, is not of shape (D,),
                or holds NaN/inf in a field the expert reads (see the module docstring).
        """
        missing = [a for a in self.followers if a not in obs]
        if missing:
            raise ValueError(f"obs lacks the followers {missing}")
        rows = [np.asarray(obs[a]) for a in self.followers]
        for a, row in zip(self.followers, rows):
            if row.shape != (self.obs_dim,):
                raise ValueError(
                    f"observation of {a!r} must have shape ({self.obs_dim},), got {row.shape}"
                )
        act = self._act(np.stack(rows))
        return {a: act[i] for i, a in enumerate(self.followers)}

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """Actions for a vector env: obs (B, A, D) → actions (B, A, 2) float32.

        Args:
            obs: Observations of every agent of every world, shape (B, A, D).
            done: Worlds that were just reset, shape (B,); their tracker and controller
                state restart.

        Returns:
            Actions, shape (B, A, 2); rows of non-follower agents are zero.

        Raises:
            ValueError: If ``obs`` does not have shape (B, A, D) with the env's A and
                D, ``done`` not shape (B,), or a field the expert reads holds NaN/inf.
        """
        obs = np.asarray(obs)
        A, D = len(self.agents), self.obs_dim
        if obs.ndim != 3 or obs.shape[1:] != (A, D):
            raise ValueError(f"obs must have shape (B, {A}, {D}), got {obs.shape}")
        if done is not None:
            done = np.asarray(done, dtype=bool)
            if done.shape != obs.shape[:1]:
                raise ValueError(f"done must have shape ({obs.shape[0]},), got {done.shape}")
            self._check_finite(obs[:, self.rows].astype(float))  # before any state changes
            mask = np.broadcast_to(done[:, None], (obs.shape[0], len(self.rows)))
            self.controller.reset(mask)  # ξ of the dynamic laws restarts in reset worlds
            if self.tracker.seen is not None:
                self.tracker.reset(mask)
        out = np.zeros((*obs.shape[:2], 2), dtype=np.float32)
        out[:, self.rows] = self._act(obs[:, self.rows])
        return out


def expert_policy(
    name: str, env: Any, *, feedforward_shrinkage: float = FEEDFORWARD_SHRINKAGE, **gains: Any
) -> ExpertPolicy:
    """The expert named ``name`` for ``env`` (a FormationEnv or FormationVectorEnv).

    Args:
        name: One of :data:`EXPERT_NAMES` (:data:`EXPERTS` and ``"des"``).
        env: The env; its ``obs_layout``, ``config.robot`` (limits) and ``config.dt`` are
            used, and ``possible_agents`` (single env) or ``agents`` (vector env).
        feedforward_shrinkage: c of the estimated leader's ω feed-forward gain
            (:data:`FEEDFORWARD_SHRINKAGE`; 0: unchanged). Not used by ``"des"``.
        **gains: Fields of the controller's gains dataclass (e.g. ``offset=0.2`` for
            ``"static_fl"``), or of :class:`controllers.navigation.follower.FollowerConfig`
            for ``"des"``; unknown fields raise ``TypeError``.

    Returns:
        The :class:`ExpertPolicy` (a :class:`~controllers.navigation.follower.DESFollowerExpert`
        for ``"des"``).

    Any other name registered in :mod:`formation_env.registry` (``"des"``, through
    :mod:`controllers.factories`, or a plugin's) is built by its registered factory.

    Raises:
        ValueError: If ``name`` is unknown, listing every registered name.
    """
    if name not in EXPERTS:  # "des" and plugins: their factory, found by name
        return make_expert(name, env, **gains)  # type: ignore[no-any-return, unused-ignore]
    cls, gains_cls = EXPERTS[name]
    cfg = env.config
    limits = cfg.robot
    fields = {f.name for f in dataclasses.fields(gains_cls)}
    if "limits" in fields:
        gains.setdefault("limits", limits)
    if "dynamic" in fields and "dynamic" not in gains:
        gains["dynamic"] = DynamicFLGains(limits=limits)
    controller = cls(gains_cls(**gains))
    agents = list(getattr(env, "possible_agents", None) or env.agents)
    return ExpertPolicy(
        controller, env.obs_layout, agents, limits, cfg.dt,
        feedforward_shrinkage=feedforward_shrinkage,
    )  # fmt: skip
