"""Observation wrappers that add a filtered leader state (thesis Ch. 4).

:class:`LeaderStateEstimator` wraps the PettingZoo parallel ``FormationEnv`` and
:class:`VectorLeaderStateEstimator` the batched ``FormationVectorEnv``. Both run one
filter per follower (one batched filter call per step for all of them), fed by the
follower's ``leader_measurement`` (range, bearing, θ_l − θ_f), its ``leader_visible``
flag (invisible: predict only) and its measured own ``pose``. They append two
``obs_layout`` fields:

| field | size | content | unit |
|---|---|---|---|
| ``leader_estimate`` | 5 | estimated x, y, θ, v, ω of own leader (±1e6) | m, m, rad, m/s, rad/s |
| ``leader_estimate_var`` | 5 | their posterior variances, in [0, 1e6] | SI² |

With ``ego_obs=True`` (the env's egocentric fields) they append two more, the estimate
re-expressed in the follower's own frame (x ahead, y to the left) as the env's
``leader_ego`` and ``slot_ego`` express a communicated leader, so a learner need not
rotate world coordinates:

| field | size | content | unit |
|---|---|---|---|
| ``leader_estimate_ego`` | 5 | estimated leader x, y, θ − θ_f in the own frame; v, ω | SI |
| ``slot_estimate_ego`` | 2 | own slot x, y in the own frame, from that leader pose | m |

(relative to the measured own pose (x_f, y_f, θ_f), clipped to ±1e6 as the estimate).

The slot is ``(x, y) + d^d (cos(θ + β^d), sin(θ + β^d))`` of the first three, the env's
``slot_ego`` rule; the env's own ``slot_ego`` (from the raw measurement) is left as it
is. Without ``ego_obs`` only ``leader_estimate`` and ``leader_estimate_var`` are appended.

Both stay inside the declared observation space: a variance past 1e6 (x of a leader
unseen for about 48 minutes, at the tuned noise) is published as 1e6, which reads
"lost"; ``infos[...]["estimator"]["cov"]`` keeps the filter's own value.
Agents without a leader (``leader_0`` when the leader learns) get zeros. The filter
steps at the env's ``dt`` with the measurement noise of its ``sensor_noise`` and the
tuned process noise unless ``noise="thesis"`` (or a :class:`LeaderNoise`) is given.
``infos[agent]["estimator"]`` (parallel) or ``infos["estimator"]`` (vector, arrays
(B, A, …)) hold ``estimate``, ``cov`` (5×5, same order), ``nis`` (NaN when not
updated) and ``error`` = estimate − truth (θ wrapped).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from estimators.factory import initial_leader_belief, make_filter
from estimators.models import LeaderNoise, leader_noise
from formation_env.kinematics import wrap_angle
from formation_env.leader_state import N_ESTIMATED, THETA

__all__ = ["LeaderStateEstimator", "VectorLeaderStateEstimator"]

_BIG = 1.0e6
#: Bounds of the published estimate [x, y, θ, v, ω] and of its variances (SI²).
_EST_LOW = np.array([-_BIG, -_BIG, -np.pi, -_BIG, -_BIG])
_EST_HIGH = np.array([_BIG, _BIG, np.pi, _BIG, _BIG])
_VAR_MAX = _BIG
#: Bounds of the egocentric fields (``ego_obs``): the estimate's, then the slot's x, y.
_EGO_LOW = np.concatenate([_EST_LOW, [-_BIG, -_BIG]])
_EGO_HIGH = np.concatenate([_EST_HIGH, [_BIG, _BIG]])


def _noise_for(env: Any, noise: LeaderNoise | str) -> LeaderNoise:
    """``noise`` itself, or the preset it names with the env's sensor σ as R."""
    if isinstance(noise, LeaderNoise):
        return noise
    base = leader_noise(noise)
    sn = getattr(env.config, "sensor_noise", True)
    if sn is True or sn is False or sn is None:
        return base
    floor = 1e-3  # a noise-free sensor still needs R > 0
    return dataclasses.replace(
        base,
        range_std=max(float(sn.range_std), floor),
        bearing_std=max(float(sn.bearing_std), floor),
        orientation_std=max(float(sn.orientation_std), floor),
    )


class _Tracker:
    """Batched filtering of observation rows (B, A, D); holds the config, not the belief."""

    def __init__(
        self, env: Any, agents: list[str], filter: str, noise: Any, params: Mapping[str, Any]
    ) -> None:
        self.layout = dict(env.obs_layout)
        for key in ("leader_measurement", "leader_visible", "pose"):
            if key not in self.layout:
                raise ValueError(f"env.obs_layout lacks {key!r}; it has {sorted(self.layout)}")
        for key in ("leader_estimate", "leader_estimate_var"):
            if key in self.layout:
                raise ValueError(f"env.obs_layout already has {key!r}: the env is wrapped twice")
        self.filter = make_filter(
            filter, dt=float(env.config.dt), noise=_noise_for(env, noise), **params
        )
        self.has_leader = np.array([not a.startswith("leader") for a in agents])
        self._leaderless = np.flatnonzero(~self.has_leader)
        D = max(s.stop for s in self.layout.values())
        self.out_layout = dict(self.layout)
        self.out_layout["leader_estimate"] = slice(D, D + 5)
        self.out_layout["leader_estimate_var"] = slice(D + 5, D + 10)
        self.ego = bool(getattr(env.config, "ego_obs", False))
        if self.ego:  # the estimate in the own frame, as the env's ego fields
            self.out_layout["leader_estimate_ego"] = slice(D + 10, D + 15)
            self.out_layout["slot_estimate_ego"] = slice(D + 15, D + 17)
        self.width = 17 if self.ego else 10  # columns appended

    def _fields(self, rows: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        L = self.layout
        z = rows[..., L["leader_measurement"]].astype(float)
        seen = (rows[..., L["leader_visible"]][..., 0] > 0.5) & self.has_leader
        pose = rows[..., L["pose"]].astype(float)
        return z, seen, pose

    def initial(self, rows: NDArray) -> Any:
        """A belief per row from the first measurement (own pose if the leader is unseen)."""
        z, seen, pose = self._fields(rows)
        return initial_leader_belief(self.filter, z, seen, pose)

    def step(self, belief: Any, rows: NDArray) -> tuple[Any, NDArray]:
        """Predict, update the seen rows; returns the belief and NIS (NaN where unseen)."""
        z, seen, pose = self._fields(rows)
        belief = self.filter.predict(belief)
        if not seen.any():
            return belief, np.full(seen.shape, np.nan)
        belief, inn = self.filter.update_with_innovation(belief, z, pose, mask=seen)
        return belief, np.where(seen, inn.nis, np.nan)

    def augment(self, rows: NDArray, belief: Any) -> NDArray[np.float32]:
        """Rows (..., A, D) with the estimate and its variances appended, (..., A, D + 10),
        and with ``ego_obs`` its egocentric fields too, (..., A, D + 17).

        The estimate is clipped to the space's ±1e6 and the variances saturate at 1e6
        (a leader unseen for very long), so every row stays in :meth:`space`.
        """
        est, var = self.estimate(belief)
        D = rows.shape[-1]
        out = np.empty((*rows.shape[:-1], D + self.width), np.float32)
        out[..., :D] = rows
        out[..., D : D + 5] = np.clip(est, _EST_LOW, _EST_HIGH)
        out[..., D + 5 : D + 10] = np.clip(var, 0.0, _VAR_MAX)
        if self.ego:
            out[..., D + 10 :] = np.clip(self.ego_fields(rows, est), _EGO_LOW, _EGO_HIGH)
        if self._leaderless.size:  # agents without a leader get zeros
            out[..., self._leaderless, D:] = 0.0
        return out

    def ego_fields(self, rows: NDArray, est: NDArray) -> NDArray:
        """``leader_estimate_ego`` and ``slot_estimate_ego`` of rows (..., D) and their
        estimates (..., 5): shape (..., 7) [m, m, rad, m/s, rad/s, m, m]."""
        own = rows[..., self.layout["pose"]].astype(float)
        slot = rows[..., self.layout["slot"]].astype(float)
        dx, dy = est[..., 0] - own[..., 0], est[..., 1] - own[..., 1]
        c, s = np.cos(own[..., 2]), np.sin(own[..., 2])
        rx, ry = c * dx + s * dy, -s * dx + c * dy  # rotated by −θ_f into the own frame
        rth = wrap_angle(est[..., THETA] - own[..., 2])
        d, beta = slot[..., 0], slot[..., 1]
        sx, sy = rx + d * np.cos(rth + beta), ry + d * np.sin(rth + beta)
        return np.stack([rx, ry, rth, est[..., 3], est[..., 4], sx, sy], -1)

    def estimate(self, belief: Any) -> tuple[NDArray, NDArray]:
        """(x, y, θ, v, ω) and their variances, shapes (..., 5) (the filter's own order)."""
        return belief.mean, belief.var

    def report(self, belief: Any, nis: NDArray, truth: NDArray) -> dict[str, NDArray]:
        est, cov = belief.mean, belief.cov
        err = est - truth
        err[..., THETA] = wrap_angle(err[..., THETA])
        return {"estimate": est, "cov": cov, "nis": nis, "error": err}

    def space(self, base: gymnasium.spaces.Box) -> gymnasium.spaces.Box:
        ego_low, ego_high = (_EGO_LOW, _EGO_HIGH) if self.ego else ([], [])
        low = np.concatenate([base.low, _EST_LOW, np.zeros(5), ego_low]).astype(np.float32)
        high = np.concatenate([base.high, _EST_HIGH, np.full(5, _VAR_MAX), ego_high])
        high = high.astype(np.float32)
        return gymnasium.spaces.Box(low, high, dtype=np.float32)


def _make_parallel_wrapper_base() -> type:
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    return BaseParallelWrapper


class LeaderStateEstimator(_make_parallel_wrapper_base()):  # type: ignore[misc]
    """PettingZoo parallel wrapper: per-follower leader-state filters on ``FormationEnv``.

    Args:
        env: A ``FormationEnv`` (``formation_v1.parallel_env(...)``).
        filter: A name of :data:`estimators.FILTERS` (default ``"srukf"``).
        noise: ``"tuned"`` (default), ``"thesis"`` or a :class:`LeaderNoise`
            (its measurement σ override the env's).
        **params: Filter options passed to :func:`estimators.make_filter`. With a
            few filters per call the SRUKF's QR posterior (the square-root Joseph form,
            the same P) is the faster one, so it is this wrapper's default for
            ``"srukf"``; pass ``posterior="downdate"`` for the rank-1 downdates.
    """

    def __init__(
        self, env: Any, filter: str = "srukf", *, noise: Any = "tuned", **params: Any
    ) -> None:
        super().__init__(env)
        if filter == "srukf":
            params = {"posterior": "qr", **params}
        agents = list(env.possible_agents)
        self._tracker = _Tracker(env, agents, filter, noise, params)
        self.obs_layout: dict[str, slice] = self._tracker.out_layout
        self._space = self._tracker.space(env.observation_space(agents[0]))
        self._belief: Any = None
        self.possible_agents = agents
        self.metadata = env.metadata

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    @property
    def belief(self) -> Any:
        """The current batched belief over ``possible_agents`` (None before reset)."""
        return self._belief

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self.env.observation_space(agent)  # validates the name
        return self._space

    def _rows(self, obs: Mapping[str, NDArray]) -> NDArray:
        return np.stack([obs[a] for a in self.possible_agents])

    def _wrap(
        self,
        obs: Mapping[str, NDArray],
        rows: NDArray,
        infos: dict[str, dict[str, Any]],
        nis: NDArray,
    ) -> dict[str, NDArray]:
        out = self._tracker.augment(rows, self._belief)
        truth = np.stack(
            [
                np.asarray(infos[a]["leader_state"], float)[:N_ESTIMATED]
                for a in self.possible_agents
            ]
        )
        rep = self._tracker.report(self._belief, nis, truth)
        for i, a in enumerate(self.possible_agents):
            if a in infos and self._tracker.has_leader[i]:
                # views of arrays made for this step, as the env's own infos are
                infos[a]["estimator"] = {k: v[i, ...] for k, v in rep.items()}
        return {a: out[i] for i, a in enumerate(self.possible_agents) if a in obs}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed, options=options)
        rows = self._rows(obs)
        self._belief = self._tracker.initial(rows)
        nis = np.full(len(self.possible_agents), np.nan)
        return self._wrap(obs, rows, infos, nis), infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if self._belief is None:
            raise RuntimeError("call reset() before step()")
        obs, rew, term, trunc, infos = self.env.step(actions)
        rows = self._rows(obs)
        self._belief, nis = self._tracker.step(self._belief, rows)
        return self._wrap(obs, rows, infos, nis), rew, term, trunc, infos


class VectorLeaderStateEstimator:
    """The same for ``FormationVectorEnv``: obs (B, A, D) -> (B, A, D + 10) (D + 17
    with ``ego_obs``).

    Worlds that auto-reset (``infos["done"]``) restart their filters from the new
    episode's first observation.

    Args:
        env: A ``FormationVectorEnv``.
        filter: A name of :data:`estimators.FILTERS` (default ``"srukf"``).
        noise: ``"tuned"`` (default), ``"thesis"`` or a :class:`LeaderNoise`.
        **params: Filter options passed to :func:`estimators.make_filter`.
    """

    def __init__(
        self, env: Any, filter: str = "srukf", *, noise: Any = "tuned", **params: Any
    ) -> None:
        self.env = env
        self._tracker = _Tracker(env, list(env.agents), filter, noise, params)
        self.obs_layout: dict[str, slice] = self._tracker.out_layout
        self.single_observation_space = self._tracker.space(env.single_observation_space)
        self._belief: Any = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.env, name)

    def reset(self, seed: int | None = None) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed)
        self._belief = self._tracker.initial(obs)
        nis = np.full(obs.shape[:2], np.nan)
        infos["estimator"] = self._tracker.report(
            self._belief, nis, infos["leader_state"][..., :N_ESTIMATED]
        )
        return self._tracker.augment(obs, self._belief), infos

    def step(self, actions: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray, dict[str, Any]]:
        if self._belief is None:
            raise RuntimeError("call reset() before step()")
        obs, rew, term, trunc, infos = self.env.step(actions)
        done = np.asarray(infos.get("done", np.zeros(obs.shape[0], bool)))
        # a world that just ended is filtered on its episode's last observation, which
        # the infos (truth, computed before the auto-reset) describe too
        last = infos["final_obs"] if done.any() else obs
        b, nis = self._tracker.step(self._belief, last)
        infos["estimator"] = self._tracker.report(b, nis, infos["leader_state"][..., :N_ESTIMATED])
        if done.any():
            infos["final_obs"] = self._tracker.augment(last, b)
            b = _select(done, self._tracker.initial(obs), b)  # new episodes start afresh
        self._belief = b
        return self._tracker.augment(obs, b), rew, term, trunc, infos


def _select(mask: NDArray, a: Any, b: Any) -> Any:
    """Belief ``a`` where ``mask`` (B,) else ``b``, field by field (any frozen belief)."""
    kw = {}
    for f in dataclasses.fields(b):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(vb, np.ndarray):
            m = mask.reshape(mask.shape + (1,) * (vb.ndim - mask.ndim))
            kw[f.name] = np.where(m, va, vb)
        elif dataclasses.is_dataclass(vb):
            kw[f.name] = _select(mask, va, vb)
        else:
            kw[f.name] = vb
    return type(b)(**kw)
