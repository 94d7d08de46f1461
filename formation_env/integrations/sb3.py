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
import re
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
from formation_env.integrations.features import ObsTransform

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
        for attr in ("num_envs", "num_agents", "obs_layout", "step", "reset"):
            if not hasattr(venv, attr):
                raise ValueError(
                    "venv must be a FormationVectorEnv (or an estimator wrapper around one), "
                    f"got {type(venv).__name__} without {attr!r}"
                )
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
