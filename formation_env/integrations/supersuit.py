"""The SuperSuit path to SB3, made correct: an adapter over ``concat_vec_envs_v1``.

The usual recipe for PettingZoo + SB3 is::

    venv = ss.pettingzoo_env_to_vec_env_v1(formation_env.parallel_env())
    venv = ss.concat_vec_envs_v1(venv, 8, num_cpus=0, base_class="stable_baselines3")

Tested with SuperSuit 3.11.0, Stable-Baselines3 2.9.2, PettingZoo 1.28.0 and Gymnasium
1.2–1.4, where that recipe trains but has four defects:

1. ``PPO(seed=…)`` and ``venv.seed()`` raise: SuperSuit's ``SB3VecEnvWrapper`` forwards
   ``seed`` to ``ConcatVecEnv``, which has none, and its ``reset()`` ignores SB3's seeds.
2. The copies are ``cloudpickle`` clones of one env. An unseeded ``reset()`` continues
   the env's seed stream (which is what keeps a copy bit-equal to its original), so an
   env reset before the copy is cloned with its stream: every copy replays the same
   episodes.
3. Truncations arrive without ``infos[i]["TimeLimit.truncated"]``, so SB3 treats the time
   limit as a terminal state and never bootstraps the value there.
4. When a copy's episode ends, SuperSuit resets it inside ``step`` and merges the reset's
   infos over the last step's: ``pose``, ``formation_error``, … of the last step read
   the next episode's first values.

:class:`SuperSuitVecEnv` wraps the ``ConcatVecEnv`` (or SuperSuit's SB3 wrapper around
one) as an SB3 ``VecEnv`` and fixes all four. ``seed(s)`` seeds the next reset, and
every ``reset()`` seeds copy ``k`` with ``s + k`` (a fresh base seed from OS entropy
when none was given; ``step`` before ``reset()`` raises), so each copy runs its own
seed stream, through its auto-resets too, and copy ``k`` equals world ``k`` of
``vector_env(...).reset(seed=s)``. An ended sub-env's info is its last step's (with
``terminal_observation``, ``TimeLimit.truncated`` and ``episode`` statistics) and the new
episode's first infos go to ``reset_infos[i]``, as SB3's own vector envs do. The same
observation transforms as the native bridge apply. The recipe, corrected::

    par = formation_env.parallel_env()
    concat = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(par), 8, num_cpus=0,
                                   base_class="stable_baselines3")
    venv = SuperSuitVecEnv(concat, par)   # or supersuit_vec_env(8) for all three lines

Only ``num_cpus=0`` is supported: with worker processes, SuperSuit 3.11.0 seeds worker
``i`` with ``s + i`` and its copies ``j`` again with ``+ j``, so copies of neighbouring
workers share seeds. The native :mod:`formation_env.integrations.sb3` VecEnv is faster anyway
(``benchmarks/bench_sb3.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from pettingzoo.utils.wrappers import BaseParallelWrapper

from formation_env.integrations import missing_library

try:
    import supersuit
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise missing_library(__name__, "supersuit and stable-baselines3", "rl") from exc

from formation_env.config import FormationConfig
from formation_env.integrations._vec_common import EpisodeStats, base_seed, sub_env_indices
from formation_env.integrations.features import ObsTransform

__all__ = ["SuperSuitVecEnv", "supersuit_vec_env"]


class SuperSuitVecEnv(VecEnv):
    """SuperSuit's concatenated vector env as a correct SB3 ``VecEnv``.

    Args:
        venv: The result of ``supersuit.concat_vec_envs_v1(...)`` with ``num_cpus=0``
            (``base_class`` ``"gymnasium"`` or ``"stable_baselines3"``).
        par_env: The PettingZoo env that was converted (for its layout and config).
        features: ``"raw"`` or ``"tracking"`` (see :mod:`formation_env.integrations.features`).

    Raises:
        ValueError: ``venv`` is not a single-process ``ConcatVecEnv``.
    """

    def __init__(self, venv: Any, par_env: Any, features: str = "raw") -> None:
        from supersuit.vector.concat_vec_env import ConcatVecEnv

        inner = getattr(venv, "venv", venv)  # unwrap SuperSuit's SB3VecEnvWrapper
        if not isinstance(inner, ConcatVecEnv):
            raise ValueError(
                "venv must be supersuit.concat_vec_envs_v1(..., num_cpus=0) (a ConcatVecEnv); "
                f"got {type(inner).__name__}. Worker processes (num_cpus > 0) give copies of "
                "neighbouring workers the same seeds in SuperSuit 3.11.0"
            )
        self.concat = inner
        self.copies = len(inner.vec_envs)
        self.A = inner.vec_envs[0].num_envs
        self._kept: list[_KeepInfos] = []
        for v in inner.vec_envs:  # SuperSuit merges the reset infos over the last step's
            if not isinstance(v.par_env, _KeepInfos):  # (not twice for a second adapter)
                v.par_env = _KeepInfos(v.par_env)
            self._kept.append(v.par_env)
        self._pars = [kept.env for kept in self._kept]  # the PettingZoo copies
        self._agents = list(self._pars[0].possible_agents)
        self.transform = ObsTransform.for_env(features, par_env)
        self.features = features
        self.render_mode = inner.render_mode
        super().__init__(inner.num_envs, self.transform.space, inner.action_space)
        self._next_seed: int | None = None
        self._actions: NDArray | None = None
        self._started = False
        self._episodes = EpisodeStats(self.num_envs)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()``: copy k gets ``seed + k``; returns per-sub-env seeds."""
        self._next_seed = base = base_seed(seed)
        return [base + i // self.A for i in range(self.num_envs)]

    def reset(self) -> NDArray[np.float32]:
        """Reset every copy with distinct seeds → obs (copies·A, F)."""
        seed = self._next_seed
        if seed is None:  # never leave the copies to their (possibly cloned) RNG state
            seed = base_seed(None)
        self._next_seed = None
        obs, infos = self.concat.reset(seed=seed)  # ConcatVecEnv: copy k gets seed + k
        self.reset_infos = list(infos)
        self._started = True
        self._reset_seeds()
        self._reset_options()
        self._episodes.clear()
        return self.transform(obs)

    def step_async(self, actions: NDArray) -> None:
        """Store actions, shape (copies·A, 2)."""
        arr = np.asarray(actions, dtype=np.float32)
        if arr.size != self.num_envs * 2:
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {arr.shape}")
        self._actions = arr.reshape(self.num_envs, 2)

    def step_wait(self) -> tuple[NDArray, NDArray, NDArray, list[dict[str, Any]]]:
        """Step every copy → (obs, rewards, dones, infos) with SB3's info keys."""
        if self._actions is None:
            raise RuntimeError("call step_async() (or step()) before step_wait()")
        if not self._started:  # the copies would run on the RNG state they were cloned with
            raise RuntimeError("call reset() before step()")
        obs, rew, term, trunc, infos = self.concat.step(self._actions)
        self._actions = None
        term = np.asarray(term, dtype=bool)
        trunc = np.asarray(trunc, dtype=bool)
        dones = term | trunc
        rewards = np.asarray(rew, dtype=np.float32)
        self._episodes.add(rewards)
        episodes = self._episodes.finish(dones)
        out: list[dict[str, Any]] = []
        for i, info in enumerate(infos):
            if not dones[i]:
                out.append(info)
                continue
            kept, agent = self._kept[i // self.A], self._agents[i % self.A]
            self.reset_infos[i] = dict(kept.reset_infos[agent])
            info = {**kept.step_infos[agent], "terminal_observation": info["terminal_observation"]}
            info["terminal_observation"] = self.transform(info["terminal_observation"])
            info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            info["episode"] = episodes[i]
            out.append(info)
        return self.transform(obs), rewards, dones, out

    def close(self) -> None:
        """Close every copy."""
        self.concat.close()

    def _indices(self, indices: Any) -> list[int]:
        return sub_env_indices(indices, self.num_envs)

    def _par(self, i: int) -> Any:
        return self._pars[i // self.A]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """An attribute of the PettingZoo copy holding each sub-env."""
        if attr_name == "render_mode":
            return [self.render_mode for _ in self._indices(indices)]
        return [getattr(self._par(i), attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute on the PettingZoo copies holding the sub-envs."""
        for k in sorted({i // self.A for i in self._indices(indices)}):
            setattr(self._pars[k], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the PettingZoo copy of each sub-env (once per copy)."""
        done: dict[int, Any] = {}
        for i in self._indices(indices):
            k = i // self.A
            if k not in done:
                par = self._pars[k]
                done[k] = getattr(par, method_name)(*method_args, **method_kwargs)
        return [done[i // self.A] for i in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: Any = None
    ) -> list[bool]:
        """PettingZoo copies are not gymnasium envs: never wrapped."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[NDArray | None]:
        """One frame per copy when ``render_mode="rgb_array"``."""
        return [par.render() for par in self._pars]


class _KeepInfos(BaseParallelWrapper):
    """Keeps the infos of a PettingZoo copy's last reset and last step.

    SuperSuit's ``MarkovVectorEnv`` resets a copy whose episode ended inside ``step`` and
    merges the reset's infos over the last step's, so ``pose``, ``formation_error``, …
    of the last step would read the next episode's first values.
    """

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.reset_infos: dict[str, dict[str, Any]] = {}
        self.step_infos: dict[str, dict[str, Any]] = {}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        obs, self.reset_infos = self.env.reset(seed=seed, options=options)
        return obs, self.reset_infos

    def step(self, actions: dict[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
        out = self.env.step(actions)
        self.step_infos = {a: dict(info) for a, info in out[4].items()}
        return out


def supersuit_vec_env(
    num_copies: int = 8,
    config: FormationConfig | None = None,
    *,
    features: str = "raw",
    **overrides: Any,
) -> SuperSuitVecEnv:
    """``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``, wrapped by the adapter.

    Args:
        num_copies: Copies of the PettingZoo env (SB3 sees ``num_copies × A`` sub-envs).
        config: Base scenario; ``overrides`` (FormationConfig fields) apply on top.
        features: ``"raw"`` or ``"tracking"``.
        **overrides: FormationConfig fields.
    """
    from formation_env.env import FormationEnv

    if not isinstance(num_copies, int) or isinstance(num_copies, bool) or num_copies < 1:
        raise ValueError(f"num_copies must be an int >= 1, got {num_copies!r}")
    par = FormationEnv(config, **overrides)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(par)
    concat = supersuit.concat_vec_envs_v1(vec, num_copies, num_cpus=0, base_class="gymnasium")
    return SuperSuitVecEnv(concat, par, features=features)
