"""Policies of the benchmark by name: ``random``, experts, learned models, any factory.

A *policy spec* is a string:

==========================  ==============================================================
spec                        policy
==========================  ==============================================================
``random``                  uniform actions in [-1, 1]², seeded
``expert:NAME``             ``controllers.expert_policy(NAME, env)`` (``des``, ``hybrid`` …)
``expert:NAME@FILTER``      the same, the env wrapped in an estimator of the leader
                            (``estimators.VectorLeaderStateEstimator(filter=FILTER)``)
``sb3:PATH``                a Stable-Baselines3 model and its ``.json``
                            (:class:`formation_env.integrations.sb3.SB3Policy`; the
                            estimator named in the ``.json``, if any, wraps the env)
``torchrl:PATH``            a TorchRL actor checkpoint (``.pt`` of
                            ``examples/train_torchrl.py``,
                            :class:`formation_env.integrations.torchrl.TorchRLPolicy`)
``shielded:SPEC``           policy SPEC behind the DES shield
                            (``controllers.navigation.follower.ShieldedPolicy``)
``MODULE:CALLABLE``         ``CALLABLE(env)`` from an importable module, returning an
                            object with ``act_batch(obs (B, A, D)[, done]) -> (B, A, 2)``
                            or a callable ``obs -> actions``
==========================  ==============================================================

:func:`make_policy` builds one for a vector env; it returns the env the policy
observes (the given one, or an estimator wrapper around it) and a :class:`Policy`.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["KINDS", "Policy", "make_policy", "parse_spec"]

#: Policy kinds with a prefix, and what follows it.
KINDS: dict[str, str] = {
    "random": "uniform random actions (no argument)",
    "expert": "NAME or NAME@FILTER (controllers.expert_policy; estimators.make_filter names)",
    "sb3": "PATH of an SB3 .zip with its .json",
    "torchrl": "PATH of a TorchRL actor checkpoint (.pt of examples/train_torchrl.py)",
    "shielded": "SPEC of another policy, run behind the DES shield",
}


@dataclass
class Policy:
    """A batched policy: ``act(obs (B, A, D), done (B,) | None) -> actions (B, A, 2)``."""

    spec: str
    act: Callable[[NDArray, NDArray | None], NDArray]


def parse_spec(spec: str) -> tuple[str, str]:
    """``(kind, argument)`` of a spec; ``kind`` is ``"callable"`` for ``MODULE:CALLABLE``.

    Raises:
        ValueError: an empty or malformed spec, listing the known kinds.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(_unknown(spec))
    if spec == "random":
        return "random", ""
    kind, sep, arg = spec.partition(":")
    if kind in KINDS and kind != "random" and sep and arg:
        return kind, arg
    if sep and arg and all(part.isidentifier() for part in kind.split(".")):
        if all(part.isidentifier() for part in arg.split(".")):
            return "callable", spec
    raise ValueError(_unknown(spec))


def _unknown(spec: object) -> str:
    kinds = "; ".join(f"{k}: {v}" for k, v in KINDS.items())
    return (
        f"unknown policy {spec!r}; known policies: 'random', 'expert:NAME', "
        f"'expert:NAME@FILTER', 'sb3:PATH', 'torchrl:PATH', 'shielded:SPEC' and "
        f"'MODULE:CALLABLE' ({kinds})"
    )


def make_policy(spec: str, env: Any, *, seed: int = 0) -> tuple[Any, Policy]:
    """Build the policy ``spec`` for the vector env ``env``.

    Args:
        spec: A policy spec (see the module docstring).
        env: A :class:`~formation_env.FormationVectorEnv`.
        seed: Seed of a random policy's generator.

    Returns:
        ``(env, policy)``: the env to step (``env`` itself or an estimator wrapper
        around it) and the policy.

    Raises:
        ValueError: an unknown spec, expert, filter or file, naming the known ones.
    """
    kind, arg = parse_spec(spec)
    if kind == "random":
        rng = np.random.default_rng(seed)

        def act_random(obs: NDArray, done: NDArray | None = None) -> NDArray:
            return rng.uniform(-1.0, 1.0, (*obs.shape[:2], 2))

        return env, Policy(spec, act_random)
    if kind == "expert":
        return _expert(spec, arg, env)
    if kind == "sb3":
        return _sb3(spec, arg, env)
    if kind == "torchrl":
        return _torchrl(spec, arg, env)
    if kind == "shielded":
        from controllers.navigation.follower import ShieldedPolicy, des_expert

        env, inner = make_policy(arg, env, seed=seed)
        last_done: list[NDArray | None] = [None]  # the shield calls its policy with obs only
        shield = ShieldedPolicy(lambda obs: inner.act(obs, last_done[0]), des_expert(env))

        def act_shielded(obs: NDArray, done: NDArray | None = None) -> NDArray:
            last_done[0] = done
            return shield.act_batch(obs, done)

        return env, Policy(spec, act_shielded)
    return env, _callable(spec, env)


def _existing(path: str, spec: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise ValueError(f"policy {spec!r}: no file {p}")
    return p


def _expert(spec: str, arg: str, env: Any) -> tuple[Any, Policy]:
    from controllers import expert_policy
    from formation_env.registry import expert_names

    name, _, filt = arg.partition("@")
    if name not in expert_names():
        raise ValueError(
            f"unknown policy {spec!r}: expert must be one of {list(expert_names())}, got {name!r}"
        )
    if filt:
        env = _estimated(env, filt, spec)
    return env, _wrap(spec, expert_policy(name, env))


def _estimated(env: Any, filt: str, spec: str) -> Any:
    from estimators import FILTERS
    from estimators.wrappers import VectorLeaderStateEstimator

    if filt not in FILTERS:
        raise ValueError(
            f"unknown policy {spec!r}: filter must be one of {list(FILTERS)}, got {filt!r}"
        )
    return VectorLeaderStateEstimator(env, filter=filt)


def _sb3(spec: str, arg: str, env: Any) -> tuple[Any, Policy]:
    from formation_env.integrations.sb3 import SB3Policy, load_metadata

    path = _existing(arg, spec)
    meta = load_metadata(path)
    if meta.get("estimator"):
        env = _estimated(env, meta["estimator"], spec)
    return env, _wrap(spec, SB3Policy.load(path, env))


def _torchrl(spec: str, arg: str, env: Any) -> tuple[Any, Policy]:
    from formation_env.integrations.torchrl import TorchRLPolicy, load_checkpoint

    path = _existing(arg, spec)
    try:
        _, meta = load_checkpoint(path)
    except ValueError as exc:
        raise ValueError(f"policy {spec!r}: {exc}") from None
    if meta.get("estimator"):
        env = _estimated(env, meta["estimator"], spec)
    return env, _wrap(spec, TorchRLPolicy.load(path, env))


def _callable(spec: str, env: Any) -> Policy:
    module, _, attr = spec.partition(":")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(
            f"policy {spec!r}: cannot import {attr!r} from {module!r}: {exc}"
        ) from None
    return _wrap(spec, factory(env))


def _wrap(spec: str, obj: Any) -> Policy:
    """A Policy around ``act_batch(obs[, done])`` or a callable ``obs -> actions``."""
    fn = getattr(obj, "act_batch", obj)
    if not callable(fn):
        raise ValueError(
            f"policy {spec!r}: got {type(obj).__name__}, which has no act_batch and is not callable"
        )
    try:
        takes_done = len(inspect.signature(fn).parameters) >= 2
    except (TypeError, ValueError):  # a builtin without a signature
        takes_done = False

    def act(obs: NDArray, done: NDArray | None = None) -> NDArray:
        out = fn(obs, done) if takes_done else fn(obs)
        return np.asarray(out, dtype=np.float64)

    if hasattr(obj, "reset"):
        obj.reset()
    return Policy(spec, act)
