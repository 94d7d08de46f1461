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

:class:`FieldSelection` cuts the raw observation to some of the env's own fields (by
``obs_layout`` name), :class:`NormalizedTransform` applies a fixed normalisation (a
``VecNormalize``'s statistics) after either, and :func:`policy_transform` builds a
policy's whole input transform from what its model file records. They need no RL
library, so every integration (SB3, TorchRL) shares them.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FEATURES",
    "TRACKING_FIELDS",
    "TRACKING_SCALE",
    "FieldSelection",
    "NormalizedTransform",
    "ObsTransform",
    "check_vector_env",
    "input_transform",
    "policy_transform",
]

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


_FIELD = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)(?::(\d+))?\])?$")


class FieldSelection:
    """The raw observation cut to some of the env's own fields (``obs_layout`` names).

    A field is named ``"name"`` (all its elements) or ``"name[i]"`` / ``"name[i:j]"``
    (elements i, or i … j−1, of it, e.g. ``"leader_estimate[3:5]"`` for the estimate's
    v, ω). The inputs are the named elements in the order given, with the bounds of the
    env's observation ``Box``. Nothing is computed from them: the selection is still the
    raw observation, only shorter.

    Args:
        fields: Field names, in input order (at least one, no element twice).
        obs_layout: The env's field → slice map.
        observation_space: The env's single-agent observation Box.

    Raises:
        ValueError: An empty selection, a name that is not in ``obs_layout`` (the message
            lists the known fields and their sizes), elements outside a field, or an
            element selected twice.
    """

    name = "raw"

    def __init__(
        self,
        fields: Sequence[str],
        obs_layout: dict[str, slice],
        observation_space: gymnasium.spaces.Box,
    ) -> None:
        if isinstance(fields, str) or not fields:
            raise ValueError(f"fields must be a non-empty list of field names, got {fields!r}")
        layout = dict(obs_layout)
        known = ", ".join(f"{k} ({v.stop - v.start})" for k, v in layout.items())
        parts: list[NDArray[np.intp]] = []
        for spec in fields:
            m = _FIELD.match(str(spec))
            if m is None or m.group(1) not in layout:
                raise ValueError(
                    f"unknown observation field {spec!r}: this env's fields (sizes) are "
                    f"{known}; select elements with 'name[i]' or 'name[i:j]'"
                )
            sl = layout[m.group(1)]
            size = sl.stop - sl.start
            lo = 0 if m.group(2) is None else int(m.group(2))
            hi = size if m.group(2) is None else (lo + 1 if m.group(3) is None else int(m.group(3)))
            if not 0 <= lo < hi <= size:
                raise ValueError(
                    f"observation field {spec!r}: {m.group(1)!r} has {size} elements "
                    f"(0 … {size - 1}), got elements [{lo}:{hi}]"
                )
            parts.append(np.arange(sl.start + lo, sl.start + hi))
        index = np.concatenate(parts)
        if len(np.unique(index)) != len(index):
            raise ValueError(f"fields select an element twice: {list(fields)}")
        self.fields = [str(f) for f in fields]
        self.sizes = [len(x) for x in parts]
        self.layout = layout
        self.index = index
        low = np.asarray(observation_space.low, np.float32)[index]
        high = np.asarray(observation_space.high, np.float32)[index]
        self.space = gymnasium.spaces.Box(low, high, (len(index),), np.float32)

    @classmethod
    def for_env(cls, fields: Sequence[str], env: Any) -> FieldSelection:
        """The selection for a FormationEnv, FormationVectorEnv or estimator wrapper."""
        space = (
            env.single_observation_space
            if hasattr(env, "single_observation_space")
            else env.observation_space(env.possible_agents[0])
        )
        return cls(fields, env.obs_layout, space)

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        """Observation rows (..., D) → the selected elements (..., F), float32."""
        return np.asarray(obs)[..., self.index].astype(np.float32, copy=False)


def input_transform(
    features: str, env: Any, fields: Sequence[str] | None = None
) -> ObsTransform | FieldSelection:
    """``features`` of ``env``'s observation, cut to ``fields`` when given (``"raw"`` only).

    Raises:
        ValueError: ``fields`` with features other than ``"raw"``, or a bad selection.
    """
    if fields is None:
        return ObsTransform.for_env(features, env)
    if features != "raw":
        raise ValueError(
            f"fields select raw observation fields; features must be 'raw', got {features!r}"
        )
    return FieldSelection.for_env(fields, env)


class NormalizedTransform:
    """An observation transform followed by fixed normalisation, SB3 ``VecNormalize``'s:
    ``clip((x − mean) / sqrt(var + epsilon), −clip, clip)``.

    Args:
        base: The transform the statistics were taken after.
        mean, var: Per-input mean and variance, shape (F,).
        clip: Bound of the normalised inputs.
        epsilon: Added to the variance.

    Raises:
        ValueError: ``mean``/``var`` do not have the transform's size F.
    """

    def __init__(
        self,
        base: ObsTransform | FieldSelection,
        mean: Any,
        var: Any,
        clip: float = 10.0,
        epsilon: float = 1e-8,
    ) -> None:
        F = base.space.shape[0]
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.sqrt(np.asarray(var, dtype=np.float64) + float(epsilon))
        if self.mean.shape != (F,) or self.std.shape != (F,):
            raise ValueError(
                f"obs_norm mean and var must have shape ({F},) (the policy's input, features "
                f"{base.name!r} of this env's layout {list(base.layout)}), got "
                f"{self.mean.shape} and {self.std.shape}: was the model trained on another "
                "observation layout (ego_obs, leader_info, an estimator)?"
            )
        self.base, self.clip = base, float(clip)
        self.space = gymnasium.spaces.Box(-self.clip, self.clip, (F,), np.float32)

    def __call__(self, obs: NDArray) -> NDArray[np.float32]:
        x = (self.base(obs) - self.mean) / self.std
        return np.clip(x, -self.clip, self.clip).astype(np.float32)


def check_vector_env(venv: Any, attrs: Sequence[str]) -> None:
    """Raise ``ValueError`` unless ``venv`` has every attribute of ``attrs``: the bridges
    take a :class:`~formation_env.vector.FormationVectorEnv` or an estimator wrapper
    around one."""
    for attr in attrs:
        if not hasattr(venv, attr):
            raise ValueError(
                "venv must be a FormationVectorEnv (or an estimator wrapper around one), "
                f"got {type(venv).__name__} without {attr!r}"
            )


def policy_transform(
    features: str,
    env: Any,
    obs_norm: dict[str, Any] | None = None,
    fields: Sequence[str] | None = None,
) -> ObsTransform | FieldSelection | NormalizedTransform:
    """The input transform of a policy: ``features`` (cut to ``fields`` when given, see
    :class:`FieldSelection`), then ``obs_norm`` if given (the
    ``{"mean", "var", "clip", "epsilon"}`` a model's ``.json`` holds)."""
    base = input_transform(features, env, fields)
    return base if not obs_norm else NormalizedTransform(base, **obs_norm)
