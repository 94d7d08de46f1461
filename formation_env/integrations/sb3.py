"""A native Stable-Baselines3 ``VecEnv`` over :class:`~formation_env.FormationVectorEnv`.

Parameter sharing: each follower of each world is one SB3 sub-env, so
``num_envs = B × A`` and one SB3 step advances all B worlds in one numpy call (no
per-agent Python envs, no SuperSuit). Sub-env ``i`` is agent ``i % A`` of world
``i // A``.

>>> from formation_env.integrations.sb3 import sb3_vec_env
>>> from stable_baselines3 import PPO
>>> venv = sb3_vec_env(16, leader="vc_wc", leader_info="communicated", features="tracking")
>>> venv.num_envs  # 16 worlds x 5 followers
80
>>> model = PPO("MlpPolicy", venv, n_steps=125, batch_size=500, seed=0).learn(10_000)
>>> model.num_timesteps  # one rollout of 125 steps x 80 sub-envs
10000

``features="raw"`` with ``fields=[...]`` gives the policy only some of the env's own
observation fields (:class:`FieldSelection`, by ``obs_layout`` name); a model's ``.json``
records them as ``fields`` and :meth:`SB3Policy.load` applies the same selection.

(SB3 collects whole rollouts of ``n_steps × num_envs`` steps: with PPO's default
``n_steps=2048`` one rollout here is 163,840 steps, whatever ``learn`` was asked for.)

What SB3 needs and gets:

* **Seeding.** ``venv.seed(s)`` (called by ``PPO(seed=s)``) makes the next ``reset()``
  seed world b with ``s + b``; ``seed()`` returns one seed per sub-env (the world's).
* **Auto-reset.** Worlds reset alone when their episode ends; the ended sub-envs get
  ``infos[i]["terminal_observation"]`` (the last observation, transformed) and
  ``infos[i]["TimeLimit.truncated"]`` (True when the end was the ``max_cycles`` time
  limit and not a termination), so SB3 bootstraps the value at the time limit.
* **Episode statistics.** ``infos[i]["episode"] = {"r", "l", "t"}`` at each episode end
  (as ``Monitor`` writes), so ``ep_rew_mean`` shows up in SB3's logs without wrappers.

``stable-baselines3`` is an optional dependency: ``pip install "formation-env[rl]"``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from formation_env.integrations import missing_library

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise missing_library(__name__, "stable-baselines3", "rl") from exc

from formation_env.config import FormationConfig
from formation_env.integrations._vec_common import EpisodeStats, base_seed, sub_env_indices
from formation_env.integrations.features import (
    FieldSelection,
    NormalizedTransform,
    ObsTransform,
    check_vector_env,
    input_transform,
    policy_transform,
)

__all__ = [
    "FieldSelection",
    "FormationSB3VecEnv",
    "NormalizedTransform",
    "SB3Policy",
    "input_transform",
    "load_metadata",
    "policy_transform",
    "save_metadata",
    "sb3_vec_env",
]

_ESTIMATOR_FIELDS = ("leader_estimate", "leader_estimate_var")


class FormationSB3VecEnv(VecEnv):
    """B formation worlds × A agents as one SB3 ``VecEnv`` of ``B·A`` sub-envs.

    Args:
        venv: A :class:`~formation_env.FormationVectorEnv`, or a
            ``estimators.VectorLeaderStateEstimator`` around one.
        features: Observation transform, ``"raw"`` or ``"tracking"``
            (see :mod:`formation_env.integrations.features`).
        fields: With ``"raw"``, the observation fields the policy sees
            (:class:`FieldSelection`); None for all of them.
        obs_norm: A fixed normalisation of the inputs (``{"mean", "var", "clip",
            "epsilon"}``, :class:`NormalizedTransform`); None for none.

    Raises:
        ValueError: ``venv`` is not a vector env (no ``num_envs``/``num_agents``), an
            unknown ``features``, a bad ``fields`` selection, or ``obs_norm`` of another
            size.
    """

    def __init__(
        self,
        venv: Any,
        features: str = "raw",
        fields: Sequence[str] | None = None,
        obs_norm: dict[str, Any] | None = None,
    ) -> None:
        check_vector_env(venv, ("num_envs", "num_agents", "obs_layout", "step", "reset"))
        self.venv = venv
        self.B, self.A = int(venv.num_envs), int(venv.num_agents)
        self.transform = policy_transform(features, venv, obs_norm, fields)
        self.features = features
        self.fields = None if fields is None else list(fields)
        self.render_mode = getattr(venv, "render_mode", None)
        super().__init__(self.B * self.A, self.transform.space, venv.single_action_space)
        self._actions: NDArray | None = None
        self._next_seed: int | None = None
        self._last_raw: NDArray | None = None
        self._episodes = EpisodeStats(self.num_envs)

    # ------------------------------------------------------------------ seeding
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()``: world b gets ``seed + b``.

        Args:
            seed: Base seed; None draws one from OS entropy.

        Returns:
            The seed of each sub-env (its world's), length ``B·A``.
        """
        self._next_seed = base = base_seed(seed)
        return [base + i // self.A for i in range(self.num_envs)]

    # ------------------------------------------------------------------ stepping
    def reset(self) -> NDArray[np.float32]:
        """Reset every world (with the seed of :meth:`seed`, once) → obs (B·A, F)."""
        seed, self._next_seed = self._next_seed, None
        obs, _ = self.venv.reset(seed=seed)
        self._last_raw = obs
        self._episodes.clear()
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._flat(obs)

    def step_async(self, actions: NDArray) -> None:
        """Store actions, shape (B·A, 2) (or anything reshapeable to it)."""
        arr = np.asarray(actions, dtype=np.float64)
        if arr.size != self.num_envs * 2:
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 2) (B·A sub-envs), got {arr.shape}"
            )
        self._actions = arr.reshape(self.B, self.A, 2)

    def step_wait(self) -> tuple[NDArray, NDArray, NDArray, list[dict[str, Any]]]:
        """Step all worlds → (obs (B·A, F), rewards (B·A,), dones (B·A,), infos)."""
        if self._actions is None:
            raise RuntimeError("call step_async() (or step()) before step_wait()")
        if self._last_raw is None:
            raise RuntimeError("call reset() before step()")
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        self._actions = None
        rewards = np.asarray(rew, dtype=np.float32).reshape(-1)
        term_f = np.asarray(term, dtype=bool).reshape(-1)
        trunc_f = np.asarray(trunc, dtype=bool).reshape(-1)
        dones = term_f | trunc_f
        self._episodes.add(rewards)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            terminal = self._flat(self._final_obs(info, obs))
            for i, episode in self._episodes.finish(dones).items():
                infos[i] = {
                    "terminal_observation": terminal[i],
                    "TimeLimit.truncated": bool(trunc_f[i] and not term_f[i]),
                    "episode": episode,
                }
        self._last_raw = obs
        return self._flat(obs), rewards, dones, infos

    def _final_obs(self, info: dict[str, Any], obs: NDArray) -> NDArray:
        """Last observations of the ended episodes, shape (B, A, D)."""
        return np.asarray(info.get("final_obs", obs))

    def _flat(self, obs: NDArray) -> NDArray[np.float32]:
        x = self.transform(obs)
        return x.reshape(self.num_envs, -1)

    # ------------------------------------------------------------------ plumbing
    def close(self) -> None:
        """Close the underlying vector env."""
        self.venv.close()

    def _indices(self, indices: Any) -> list[int]:
        return sub_env_indices(indices, self.num_envs)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """An attribute of the vector env, once per requested sub-env (they share it)."""
        if attr_name == "render_mode":
            value = self.render_mode
        else:
            value = getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute of the shared vector env (``indices`` must cover every sub-env)."""
        if indices is not None and len(self._indices(indices)) != self.num_envs:
            raise ValueError(
                "set_attr on a subset of sub-envs is not possible: the followers of a world "
                "share one vector env; pass indices=None"
            )
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the shared vector env once; its result repeats per sub-env."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: Any = None
    ) -> list[bool]:
        """No sub-env is a gymnasium wrapper (there are no per-agent gymnasium envs)."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[NDArray | None]:
        """One RGB frame per world (``render_mode="rgb_array"``), world order."""
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.B)]
        return [self.venv.render(b) for b in range(self.B)]

    def render(self, mode: str | None = None) -> NDArray | None:
        """An RGB frame of world 0 (``render_mode="rgb_array"``), else None."""
        if self.render_mode is None:
            return None
        return self.venv.render(0)


def sb3_vec_env(
    num_worlds: int = 16,
    config: FormationConfig | None = None,
    *,
    features: str = "raw",
    fields: Sequence[str] | None = None,
    obs_norm: dict[str, Any] | None = None,
    estimator: str | None = None,
    render_mode: str | None = None,
    **overrides: Any,
) -> FormationSB3VecEnv:
    """Build the SB3 VecEnv: ``num_worlds`` worlds, every follower a sub-env.

    Args:
        num_worlds: B, worlds stepped together (SB3 sees ``B × A`` sub-envs).
        config: Base scenario; ``overrides`` (FormationConfig fields) apply on top.
        features: ``"raw"`` or ``"tracking"`` (see :mod:`formation_env.integrations.features`).
        fields: With ``"raw"``, the observation fields to keep (:class:`FieldSelection`;
            the estimator's fields included); None for all.
        obs_norm: A fixed input normalisation (:class:`NormalizedTransform`); None for none.
        estimator: A filter name (e.g. ``"srukf"``) to add ``leader_estimate`` through
            ``estimators.VectorLeaderStateEstimator``; None for none.
        render_mode: ``"rgb_array"`` or None.
        **overrides: FormationConfig fields.

    Returns:
        The :class:`FormationSB3VecEnv`.
    """
    from formation_env.vector import FormationVectorEnv

    if not isinstance(num_worlds, int) or isinstance(num_worlds, bool) or num_worlds < 1:
        raise ValueError(f"num_worlds must be an int >= 1, got {num_worlds!r}")
    venv: Any = FormationVectorEnv(num_worlds, config, render_mode=render_mode, **overrides)
    if estimator is not None:
        from estimators.wrappers import VectorLeaderStateEstimator

        venv = VectorLeaderStateEstimator(venv, filter=estimator)
    return FormationSB3VecEnv(venv, features=features, fields=fields, obs_norm=obs_norm)


#: Suffix of the JSON file saved beside a model: the env settings it was trained on.
META_SUFFIX = ".json"


def _meta_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_suffix(META_SUFFIX) if p.suffix == ".zip" else Path(str(p) + META_SUFFIX)


def save_metadata(model_path: str | Path, meta: dict[str, Any]) -> Path:
    """Write ``meta`` (features, estimator, env fields, command line) beside a model.

    Args:
        model_path: The model's ``.zip`` path.
        meta: JSON-serializable settings; must hold ``"features"``.

    Returns:
        The JSON path.
    """
    if "features" not in meta:
        raise ValueError(f"meta must hold 'features', got keys {sorted(meta)}")
    path = _meta_path(model_path)
    path.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return path


def load_metadata(model_path: str | Path) -> dict[str, Any]:
    """The settings saved beside a model by :func:`save_metadata`.

    Raises:
        FileNotFoundError: No JSON beside the model.
    """
    path = _meta_path(model_path)
    if not path.exists():
        raise FileNotFoundError(
            f"no metadata {path} beside the model {model_path}: it holds the observation "
            "features and estimator the policy was trained with (written by "
            "examples/train_sb3_ppo.py)"
        )
    return dict(json.loads(path.read_text()))


class SB3Policy:
    """A trained SB3 model acting on a vector env like an expert (``act_batch``).

    Args:
        model: A loaded SB3 algorithm (``PPO.load(...)``) or its ``policy``.
        transform: The observation transform it was trained with (an
            :class:`~formation_env.integrations.features.ObsTransform`, or a
            :class:`NormalizedTransform` when it trained behind ``VecNormalize``).
        deterministic: Use the mean action (True) or sample.
    """

    def __init__(
        self,
        model: Any,
        transform: ObsTransform | FieldSelection | NormalizedTransform,
        *,
        deterministic: bool = True,
    ) -> None:
        self.model = model
        self.transform = transform
        self.deterministic = deterministic

    @classmethod
    def load(cls, path: str | Path, env: Any, *, deterministic: bool = True) -> SB3Policy:
        """Load ``path`` (a PPO ``.zip`` with its ``.json``) for ``env``'s observation layout.

        The ``.json``'s ``features`` and, when present, ``fields`` (the observation fields
        it saw) and ``obs_norm`` (the ``VecNormalize`` statistics of training) make the
        input transform (:func:`policy_transform`).

        Raises:
            FileNotFoundError: The model or its metadata is missing.
            ValueError: The metadata names an algorithm other than PPO/SAC/TD3/A2C.
        """
        import stable_baselines3 as sb3

        meta = load_metadata(path)
        algo = meta.get("algo", "PPO")
        if algo not in ("PPO", "SAC", "TD3", "A2C"):
            raise ValueError(f"metadata algo must be PPO, SAC, TD3 or A2C, got {algo!r}")
        model = getattr(sb3, algo).load(str(path), device="cpu")
        transform = policy_transform(
            meta["features"], env, meta.get("obs_norm"), meta.get("fields")
        )
        return cls(model, transform, deterministic=deterministic)

    def reset(self) -> None:
        """Stateless (an MLP); present for the expert interface."""

    def act_batch(self, obs: NDArray, done: NDArray | None = None) -> NDArray[np.float32]:
        """Actions for obs (B, A, D) → (B, A, 2) float32 in [-1, 1]."""
        obs = np.asarray(obs)
        x = self.transform(obs).reshape(-1, self.transform.space.shape[0])
        act, _ = self.model.predict(x, deterministic=self.deterministic)
        return np.clip(act, -1.0, 1.0).astype(np.float32).reshape(*obs.shape[:2], 2)
