"""Every public entry point that takes ``**kwargs`` rejects a keyword it does not know,
with a message naming it (python-control's kwargs meta-test).

:func:`_entry_points` finds them all by inspection, over every module of the four
packages; each needs a call in :data:`CALLS` (or a reason in :data:`EXEMPT`), so a new
one cannot be added without a test of its keyword check.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import baselines
import controllers
import estimators
import formation_env

BAD = "no_such_keyword_xyz"
DEPRECATED_ALIASES = {"formation_env.sb3", "formation_env.supersuit", "formation_env.features"}


def _modules() -> list[Any]:
    out = []
    for pkg in (formation_env, controllers, estimators, baselines):
        out.append(pkg)
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if info.name in DEPRECATED_ALIASES:
                continue
            try:
                out.append(importlib.import_module(info.name))
            except ImportError:  # an optional library (ray, stable-baselines3) is missing
                continue
    return out


def _takes_kwargs(fn: Any) -> bool:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def _entry_points() -> set[str]:
    """Qualified names of the public functions, and public methods of public classes,
    that take ``**kwargs`` (functools.partial objects count as their function)."""
    found = set()
    for mod in _modules():
        names = getattr(mod, "__all__", [n for n in vars(mod) if not n.startswith("_")])
        for name in names:
            obj = getattr(mod, name, None)
            if getattr(obj, "__module__", None) != mod.__name__:
                continue  # re-exported: counted where it is defined
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith("_") and attr not in ("__init__", "__call__"):
                        continue
                    fn = getattr(member, "__func__", member)
                    if inspect.isfunction(fn) and _takes_kwargs(fn):
                        found.add(f"{mod.__name__}.{name}.{attr}")
            elif inspect.isfunction(obj) and _takes_kwargs(obj):
                found.add(f"{mod.__name__}.{name}")
    return found


def _env() -> Any:
    return formation_env.parallel_env(n_followers=1)


def _venv() -> Any:
    return formation_env.vector_env(2, n_followers=1)


def _sb3(name: str) -> Callable[[], Any]:
    def call() -> Any:
        pytest.importorskip("stable_baselines3")
        pytest.importorskip("supersuit")
        module = importlib.import_module(f"formation_env.integrations.{name}")
        if name == "sb3":
            return module.sb3_vec_env(1, n_followers=1, **{BAD: 1})
        return module.supersuit_vec_env(1, n_followers=1, **{BAD: 1})

    return call


def _torchrl() -> Any:
    pytest.importorskip("torchrl")
    from formation_env.integrations.torchrl import torchrl_env

    return torchrl_env(1, n_followers=1, **{BAD: 1})


def _env_method(name: str) -> Callable[[], Any]:
    def call() -> Any:
        pytest.importorskip("stable_baselines3")
        pytest.importorskip("supersuit")
        module = importlib.import_module(f"formation_env.integrations.{name}")
        maker = module.sb3_vec_env if name == "sb3" else module.supersuit_vec_env
        return maker(1, n_followers=1).env_method("state", **{BAD: 1})

    return call


def _policy_env() -> Any:
    from baselines.experiment import ExperimentConfig, make_policy_env

    return make_policy_env(ExperimentConfig(), "ukf", **{BAD: 1})


def _config_from_args() -> Any:
    from baselines.experiment import ExperimentConfig
    from baselines.report import config_from_args, experiment_parser

    p = experiment_parser("x", "x", ExperimentConfig(), out=Path("out"), quick=None)
    return config_from_args(p, p.parse_args([]), ExperimentConfig, {}, **{BAD: 1})


#: Entry point → a call that passes it the unknown keyword ``BAD``.
CALLS: dict[str, Callable[[], Any]] = {
    "formation_env.env.FormationEnv.__init__": lambda: formation_env.FormationEnv(**{BAD: 1}),
    "formation_env.vector.FormationVectorEnv.__init__": lambda: formation_env.FormationVectorEnv(
        2, **{BAD: 1}
    ),
    "formation_env.single.SingleAgentEnv.__init__": lambda: importlib.import_module(
        "formation_env.single"
    ).SingleAgentEnv(**{BAD: 1}),
    "formation_env.formation_v1.parallel_env": lambda: formation_env.parallel_env(**{BAD: 1}),
    "formation_env.formation_v1.env": lambda: formation_env.env(**{BAD: 1}),
    "formation_env.formation_v1.raw_env": lambda: formation_env.raw_env(**{BAD: 1}),
    "formation_env.formation_v1.vector_env": lambda: formation_env.vector_env(2, **{BAD: 1}),
    "formation_env.registry.make_expert": lambda: formation_env.registry.make_expert(
        "static_fl", _env(), **{BAD: 1}
    ),
    "formation_env.registry.Registry.make": lambda: formation_env.registry.EXPERTS.make(
        "lyapunov", _env(), **{BAD: 1}
    ),
    "formation_env.integrations.sb3.sb3_vec_env": _sb3("sb3"),
    "formation_env.integrations.supersuit.supersuit_vec_env": _sb3("supersuit"),
    "formation_env.integrations.torchrl.torchrl_env": _torchrl,
    "formation_env.integrations.sb3.FormationSB3VecEnv.env_method": _env_method("sb3"),
    "formation_env.integrations.supersuit.SuperSuitVecEnv.env_method": _env_method("supersuit"),
    "controllers.expert.expert_policy": lambda: controllers.expert_policy(
        "dynamic_fl", _venv(), **{BAD: 1}
    ),
    "controllers.factories.des": lambda: importlib.import_module("controllers.factories").des(
        _env(), **{BAD: 1}
    ),
    "controllers.navigation.follower.des_expert": lambda: importlib.import_module(
        "controllers.navigation.follower"
    ).des_expert(_env(), **{BAD: 1}),
    "estimators.factory.make_filter": lambda: estimators.make_filter("ukf", **{BAD: 1}),
    "estimators.srukf.SRUKF.__init__": lambda: estimators.SRUKF(
        estimators.leader_model("tuned"), 0.5, **{BAD: 1}
    ),
    "estimators.models.StateSpaceModel.with_changes": lambda: (
        estimators.leader_model("tuned").with_changes(**{BAD: 1})
    ),
    "estimators.wrappers.LeaderStateEstimator.__init__": lambda: estimators.LeaderStateEstimator(
        _env(), "ekf", **{BAD: 1}
    ),
    "estimators.wrappers.VectorLeaderStateEstimator.__init__": lambda: (
        estimators.VectorLeaderStateEstimator(_venv(), "ekf", **{BAD: 1})
    ),
    "baselines.experiment.make_policy_env": _policy_env,
    "baselines.report.config_from_args": _config_from_args,
}

#: Entry points that take ``**kwargs`` but have no keyword to check, and why.
EXEMPT: dict[str, str] = {
    name: "a retired version: every call raises DeprecatedEnv saying what changed"
    for name in (
        "formation_env.formation_v0.env",
        "formation_env.formation_v0.parallel_env",
        "formation_env.formation_v0.raw_env",
        "formation_env.formation_v0.vector_env",
    )
}


def test_every_kwargs_entry_point_has_a_check():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        found = _entry_points()
    assert {"formation_env.formation_v1.parallel_env", "controllers.expert.expert_policy"} <= found
    assert sorted(found - set(CALLS) - set(EXEMPT)) == []  # a new one: add it to CALLS
    assert sorted(set(CALLS) - found) == []  # a stale entry


@pytest.mark.parametrize("name", sorted(CALLS))
def test_unknown_keyword_is_rejected_by_name(name):
    with pytest.raises((TypeError, ValueError)) as exc:
        CALLS[name]()
    assert BAD in str(exc.value), f"{name}: {type(exc.value).__name__}: {exc.value}"
