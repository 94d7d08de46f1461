"""Observation transforms for learned policies: the raw vector, or tracking features.

A learned follower sees its observation row through one of :data:`FEATURES`:

* ``"raw"``: the env's observation unchanged (absolute poses in the world frame; pair it
  with ``VecNormalize``).
* ``"tracking"``: the same information re-expressed the way the thesis's controllers
  use it, so a small MLP need not learn rotations of world coordinates. From the
  leader's state (``leader_estimate`` of the estimator wrappers, else ``leader_state``
  of ``leader_info="communicated"``), the follower's measured pose and its slot, the
  feed-forward virtual follower of Eq. 3.1–3.3 gives the tracking errors of Eq. 3.8 in
  the follower's frame. The features (all dimensionless, roughly in [-1, 1]):

  ====  =========================  ==========================================
  idx   name                       definition
  ====  =========================  ==========================================
  0, 1  ``e1``, ``e2``             tracking errors / ``TRACKING_SCALE`` [m/m]
  2, 3  ``sin_e3``, ``cos_e3``     heading error e3 = wrap(θ^f − θ_s)
  4, 5  ``v_ff``, ``w_ff``         feed-forward v^f / v_max, ω^f / ω_max
  6, 7  ``v``, ``w``               own applied v / v_max, ω / ω_max
  8, 9  ``v_l``, ``w_l``           leader v_l / v_max, ω_l / ω_max
  10    ``d``                      slot distance d^d / 3 m
  11,12 ``cos_beta``, ``sin_beta``  slot bearing β^d
  13    ``visible``                leader_visible
  14    ``sonar_min``              nearest sonar echo / max range
  ====  =========================  ==========================================

  The transform is a pure function of the observation row: no hidden state, the same
  call serves training and evaluation, batched over leading axes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

__all__ = ["FEATURES", "TRACKING_FIELDS", "TRACKING_SCALE", "ObsTransform"]

#: Names accepted by :class:`ObsTransform`.
FEATURES: tuple[str, ...] = ("raw", "tracking")
#: Names of the ``"tracking"`` features, in order.
TRACKING_FIELDS: tuple[str, ...] = (
    "e1",
    "e2",
    "sin_e3",
    "cos_e3",
    "v_ff",
    "w_ff",
    "v",
    "w",
    "v_l",
    "w_l",
    "d",
    "cos_beta",
    "sin_beta",
    "visible",
    "sonar_min",
)
#: Tracking errors are divided by this [m] (0.2 m error → feature 1).
TRACKING_SCALE = 0.2
_CLIP = 10.0


class ObsTransform:
    """Maps observation rows (..., D) to policy inputs (..., F), float32.

    Args:
        name: One of :data:`FEATURES`.
        obs_layout: The env's field → slice map.
        observation_space: The env's single-agent observation Box (used for ``"raw"``).
        v_max: Robot linear speed limit [m/s].
        w_max: Robot angular speed limit [rad/s].
        max_range: Sonar maximum range [m].

    Raises:
        ValueError: Unknown ``name``, or ``"tracking"`` without a leader state field.
    """

    def __init__(
        self,
        name: str,
        obs_layout: Mapping[str, slice],
        observation_space: gymnasium.spaces.Box,
        *,
        v_max: float,
        w_max: float,
        max_range: float,
    ) -> None:
        if name not in FEATURES:
            raise ValueError(f"features must be one of {FEATURES}, got {name!r}")
        layout = dict(obs_layout)
        if name == "tracking" and not ({"leader_estimate", "leader_state"} & set(layout)):
            raise ValueError(
                "features='tracking' needs the leader's velocity in the observation: use "
                "leader_info='communicated' or the estimator wrapper (leader_estimate); the "
                f"observation has only {sorted(layout)}"
            )
        self.name = name
        self.layout = layout
        self.v_max, self.w_max, self.max_range = float(v_max), float(w_max), float(max_range)
        if name == "raw":
            self.space = observation_space
        else:
            F = len(TRACKING_FIELDS)
            self.space = gymnasium.spaces.Box(-_CLIP, _CLIP, (F,), np.float32)

    @classmethod
    def for_env(cls, name: str, env: Any) -> ObsTransform:
        """The transform for a FormationEnv, FormationVectorEnv or estimator wrapper."""
        cfg = env.config
        space = (
            env.single_observation_space
            if hasattr(env, "single_observation_space")
            else env.observation_space(env.possible_agents[0])
        )
        return cls(
            name,
            env.obs_layout,
            space,
            v_max=cfg.robot.v_max,
            w_max=cfg.robot.w_max,
            max_range=cfg.sonar.max_range,
        )

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        """Transform observation rows.

        Args:
            obs: Observations, shape (..., D).

        Returns:
            Policy inputs, shape (..., F), float32.
        """
        obs = np.asarray(obs)
        if self.name == "raw":
            return obs.astype(np.float32, copy=False)
        from controllers.feedforward import feedforward
        from controllers.tracking import tracking_errors

        L = self.layout
        x = obs.astype(np.float64)
        own = x[..., L["pose"]]
        if "leader_estimate" in L:
            est = x[..., L["leader_estimate"]]
            lp, lv, la = est[..., :3], est[..., 3:5], np.zeros((*est.shape[:-1], 2))
        else:
            st = x[..., L["leader_state"]]
            lp, lv, la = st[..., :3], st[..., 3:5], st[..., 5:7]
        slot = x[..., L["slot"]]
        ff = feedforward(lp, lv, la, slot)  # Eq. (3.1)–(3.3)
        e = tracking_errors(ff.pose, own)  # Eq. (3.8)
        vel = x[..., L["velocity"]]
        vmax, wmax = self.v_max, self.w_max
        out = np.stack(
            [
                e[..., 0] / TRACKING_SCALE,
                e[..., 1] / TRACKING_SCALE,
                np.sin(e[..., 2]),
                np.cos(e[..., 2]),
                ff.v / vmax,
                ff.omega / wmax,
                vel[..., 0] / vmax,
                vel[..., 1] / wmax,
                lv[..., 0] / vmax,
                lv[..., 1] / wmax,
                slot[..., 0] / 3.0,
                np.cos(slot[..., 1]),
                np.sin(slot[..., 1]),
                x[..., L["leader_visible"]][..., 0],
                x[..., L["sonar"]].min(axis=-1) / self.max_range,
            ],
            axis=-1,
        )
        return np.clip(out, -_CLIP, _CLIP).astype(np.float32)
