"""The env's own expert (``FormationConfig.expert`` → ``expert_action``): reset with the
env, carried by copies and pickles, batched in the vector env, built through the
registry."""

from __future__ import annotations

import copy
import pathlib
import pickle
import sys

import numpy as np
import pytest

import formation_env
from controllers import EXPERT_NAMES, expert_policy
from formation_env import registry

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _labels(infos):
    return np.stack(
        [infos[a]["expert_action"] for a in sorted(infos) if "expert_action" in infos[a]]
    )


def _episode(env, steps, seed):
    """Reset with ``seed`` and step with the expert's labels; labels of every step."""
    obs, infos = env.reset(seed=seed)
    labels = [_labels(infos)]
    for _ in range(steps):
        act = {a: infos[a]["expert_action"] for a in env.agents if "expert_action" in infos[a]}
        obs, _, term, trunc, infos = env.step(act)
        labels.append(_labels(infos))
        if any(term.values()) or any(trunc.values()):
            break
    return np.stack(labels)


@pytest.mark.parametrize("name", ["blended_hybrid", "dynamic_fl", "des"])
def test_reset_after_an_episode_labels_like_a_fresh_env(name):
    kw = {"scenario": "office", "expert": name, "max_cycles": 60}
    env = formation_env.parallel_env(**kw)
    _episode(env, 60, seed=1)  # leaves tracker, ξ (and the DES's modes) mid-run
    again = _episode(env, 30, seed=2)
    fresh = _episode(formation_env.parallel_env(**kw), 30, seed=2)
    np.testing.assert_array_equal(again, fresh)


@pytest.mark.parametrize("name", ["blended_hybrid", "dynamic_fl", "des"])
@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_made_mid_episode_keep_the_expert_state(name, how):
    env = formation_env.parallel_env(scenario="office", expert=name, max_cycles=200)
    obs, infos = env.reset(seed=3)
    for _ in range(40):
        obs, _, _, _, infos = env.step({a: infos[a]["expert_action"] for a in env.agents})
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.expert is not env.expert
    for _ in range(40):
        act = {a: infos[a]["expert_action"] for a in env.agents}
        infos = env.step(act)[4]
        twin_infos = twin.step(act)[4]
        np.testing.assert_array_equal(_labels(twin_infos), _labels(infos))


def test_vector_env_labels_every_world_like_its_single_env():
    """World b of a vector env with ``expert=`` labels as a single env seeded s + b;
    a world that auto-resets restarts its expert (done mask), the others keep theirs."""
    B, T, name = 3, 25, "blended_hybrid"
    venv = formation_env.vector_env(B, scenario="office", expert=name, max_cycles=T)
    obs, infos = venv.reset(seed=10)
    envs = [formation_env.parallel_env(scenario="office", expert=name, max_cycles=T)
            for _ in range(B)]  # fmt: skip
    single = [e.reset(seed=10 + b)[1] for b, e in enumerate(envs)]
    rows = [venv.agents.index(a) for a in envs[0].possible_agents]
    for k in range(T):
        assert infos["expert_action"].shape == (B, venv.num_agents, 2)
        for b in range(B):
            np.testing.assert_allclose(
                infos["expert_action"][b, rows], _labels(single[b]), rtol=0, atol=1e-6
            )
        act = infos["expert_action"]
        obs, _, _, trunc, infos = venv.step(act)
        if k < T - 1:
            single = [e.step({a: act[b, rows[i]] for i, a in enumerate(e.agents)})[4]
                      for b, e in enumerate(envs)]  # fmt: skip
    assert infos["done"].all() and trunc.all()
    # after the auto-reset every world's label is a fresh expert's on the new obs
    fresh = expert_policy(name, venv).act_batch(obs)
    np.testing.assert_array_equal(infos["expert_action"], fresh)


def test_vector_env_reset_restarts_its_expert():
    venv = formation_env.vector_env(2, expert="dynamic_fl", max_cycles=100)
    obs, infos = venv.reset(seed=0)
    first = infos["expert_action"]
    for _ in range(30):
        obs, *_, infos = venv.step(infos["expert_action"])
    _, infos = venv.reset(seed=0)
    np.testing.assert_array_equal(infos["expert_action"], first)


def test_bad_expert_name_fails_in_the_config_listing_every_name():
    with pytest.raises(ValueError, match=r"FormationConfig.expert must be one of \[") as exc:
        formation_env.FormationConfig(expert="bogus")
    for name in EXPERT_NAMES:
        assert repr(name) in str(exc.value)
    assert "'des'" in str(exc.value) and "got 'bogus'" in str(exc.value)
    with pytest.raises(ValueError, match=r"expert name must be one of \[.*'des'.*\], got 'pid'"):
        expert_policy("pid", formation_env.parallel_env())


def test_env_builds_its_expert_through_the_registry(monkeypatch):
    calls = []

    class Zero:
        def __init__(self, env, **settings):
            calls.append(("build", env))

        def reset(self):
            calls.append(("reset", None))

        def __call__(self, obs):
            return {a: np.full(2, 0.25, np.float32) for a in obs}

    monkeypatch.setitem(registry.EXPERTS.factories, "zero", Zero)
    assert "zero" in registry.expert_names()
    env = formation_env.parallel_env(expert="zero")
    _, infos = env.reset(seed=0)
    assert calls == [("build", env)]  # built on first use, after the sim reset
    np.testing.assert_array_equal(infos["follower_0"]["expert_action"], [0.25, 0.25])
    env.reset(seed=1)
    assert calls[-1] == ("reset", None)
    with pytest.raises(TypeError, match="must be callable"):
        registry.register_expert("x", 3)
    with pytest.raises(ValueError, match="non-empty str"):
        registry.register_expert("", Zero)


def test_entry_points_name_experts_without_importing_their_module(tmp_path, monkeypatch):
    """An installed distribution's ``formation_env.experts`` entry point is a valid
    ``FormationConfig.expert`` before its module is imported; building imports it."""
    dist = tmp_path / "hx_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: hx-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[formation_env.experts]\nhx_plugin_expert = hx_plugin_mod:make\n"
    )
    (tmp_path / "hx_plugin_mod.py").write_text(
        "import controllers\n"
        "def make(env, **settings):\n"
        "    return controllers.expert_policy('static_fl', env, **settings)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    registry._entry_points.cache_clear()
    try:
        assert "hx_plugin_expert" in registry.expert_names()
        env = formation_env.parallel_env(expert="hx_plugin_expert")
        assert "hx_plugin_mod" not in sys.modules
        obs, infos = env.reset(seed=0)
        assert "hx_plugin_mod" in sys.modules
        ref = expert_policy("static_fl", formation_env.parallel_env())(obs)
        np.testing.assert_array_equal(infos["follower_0"]["expert_action"], ref["follower_0"])
    finally:
        sys.modules.pop("hx_plugin_mod", None)
        registry._entry_points.cache_clear()


def test_pyproject_entry_points_match_the_registered_experts():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

    from controllers import factories

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    eps = meta["project"]["entry-points"][registry.ENTRY_POINT_GROUP]
    assert set(eps) == set(EXPERT_NAMES) == set(factories.FACTORIES)
    for name, target in eps.items():
        module, attr = target.split(":")
        assert module == "controllers.factories"
        assert getattr(factories, attr) is factories.FACTORIES[name]
        assert registry.EXPERTS.factories[name] is factories.FACTORIES[name]
