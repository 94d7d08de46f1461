"""Gymnasium and PettingZoo registrations: ``make`` and ``make_vec`` by id."""

import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pettingzoo
import pytest

import formation_env
from formation_env.env import FormationEnv
from formation_env.single import SingleAgentEnv

ROOT = Path(__file__).resolve().parents[2]


def _fresh_python(code: str) -> str:
    """Run ``code`` in a new interpreter (nothing imported yet) → its stdout."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=120, check=True)
    return out.stdout


def test_gymnasium_make_by_module_prefixed_id_needs_no_import():
    out = _fresh_python(
        "import sys, gymnasium\n"
        "assert 'formation_env' not in sys.modules\n"
        "env = gymnasium.make('formation_env:formation_env/Follower-v1', n_followers=2)\n"
        "obs, _ = env.reset(seed=0)\n"
        "venv = gymnasium.make_vec('formation_env:formation_env/Follower-v1', 3, n_followers=2)\n"
        "vobs, _ = venv.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape, vobs.shape)\n"
    )
    assert out.split() == ["SingleAgentEnv", "(30,)", "(3,", "30)"]


def test_bare_ids_need_the_import_as_the_readme_says():
    """Gymnasium >= 1.0 and PettingZoo 1.28 load no plugins: the README says so."""
    out = _fresh_python(
        "import gymnasium, pettingzoo\n"
        "for make in (lambda: gymnasium.make('formation_env/Follower-v1'),\n"
        "             lambda: pettingzoo.make('parallel', 'formation_env/formation-v1')):\n"
        "    try:\n"
        "        make()\n"
        "        print('made')\n"
        "    except Exception as e:\n"
        "        print(type(e).__name__)\n"
    )
    assert out.split() == ["NamespaceNotFound", "NamespaceNotFound"]


def test_gymnasium_make_and_make_vec_after_import():
    env = gymnasium.make("formation_env/Follower-v1", n_followers=2, max_cycles=20)
    assert isinstance(env.unwrapped, SingleAgentEnv)
    assert env.spec is not None and env.spec.id == "formation_env/Follower-v1"
    obs, _ = env.reset(seed=4)
    ref, _ = SingleAgentEnv(n_followers=2, max_cycles=20).reset(seed=4)
    np.testing.assert_array_equal(obs, ref)
    venv = gymnasium.make_vec("formation_env/Follower-v1", num_envs=3, n_followers=2,
                              max_cycles=20)
    vobs, _ = venv.reset(seed=10)
    for i in range(3):  # slot i is seeded 10 + i
        ref, _ = SingleAgentEnv(n_followers=2, max_cycles=20).reset(seed=10 + i)
        np.testing.assert_array_equal(vobs[i], ref)
    for _ in range(25):  # through the auto-reset at max_cycles
        vobs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
        assert venv.single_observation_space.contains(vobs[0]) and np.all(np.isfinite(rew))
    venv.close()


@pytest.mark.parametrize("kind", ["parallel", "aec"])
def test_pettingzoo_make_after_import(kind):
    env = pettingzoo.make(kind, formation_env.REGISTRY_ID, n_followers=2, max_cycles=7)
    assert isinstance(env.unwrapped, FormationEnv)
    assert env.unwrapped.config.n_followers == 2 and env.unwrapped.config.max_cycles == 7
    assert env.metadata["name"] == "formation_v1"


def test_every_listed_version_is_registered():
    for gym_id, entry_point in formation_env.GYMNASIUM_ENVS.items():
        assert gymnasium.spec(gym_id).entry_point == entry_point
    for pz_id, (parallel, aec) in formation_env.PETTINGZOO_ENVS.items():
        assert pettingzoo.spec("parallel", pz_id).entry_point == parallel
        assert pettingzoo.spec("aec", pz_id).entry_point == aec
    assert formation_env.REGISTRY_ID in formation_env.PETTINGZOO_ENVS


# ------------------------------------------------------------ experts' and leaders' registries
def test_map_default_leader_resolves_through_the_entry_point_without_importing_controllers():
    out = _fresh_python(
        "import sys\n"
        "import formation_env\n"
        "cfg = formation_env.FormationConfig(scenario='office')\n"
        "print(cfg.leader_policy, 'controllers' in sys.modules)\n"
        "env = formation_env.parallel_env(scenario='office', n_followers=2)\n"
        "print(type(env.sim.driver.policy).__name__, 'controllers.navigation.leader' in sys.modules)\n"
    )
    assert out.split() == ["des", "False", "DESLeader", "True"]


def test_pyproject_leader_entry_points_match_the_registered_leaders():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

    from controllers import factories
    from formation_env import registry

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    eps = meta["project"]["entry-points"][registry.LEADER_GROUP]
    assert set(eps) == set(factories.LEADER_FACTORIES) == {"des"}
    for name, target in eps.items():
        module, attr = target.split(":")
        assert module == "controllers.factories"
        assert getattr(factories, attr) is factories.LEADER_FACTORIES[name]
        assert registry.LEADERS.factories[name] is factories.LEADER_FACTORIES[name]
    for map_name in ("office", "corridor", "obstacles"):
        assert formation_env.FormationConfig(scenario=map_name).leader_policy == "des"


def test_unknown_leaders_fail_listing_every_known_name(monkeypatch):
    from formation_env import registry

    with pytest.raises(ValueError) as exc:
        formation_env.FormationConfig(leader="bogus")
    msg = str(exc.value)
    assert msg.startswith("FormationConfig.leader must be one of ['vc_wc', 'vd_wc'")
    assert "'des'" in msg and msg.endswith(", 'agent' or a callable, got 'bogus'")
    # nothing registered (a source tree without the installed entry points, controllers
    # not imported): the map's default leader fails in the config, saying how to fix it
    monkeypatch.setattr(registry.LEADERS, "factories", {})
    monkeypatch.setattr(registry, "_entry_points", lambda group: {})
    with pytest.raises(
        ValueError,
        match=r"FormationConfig.leader \(map 'office''s default_leader\) must be one of "
        r"\['vc_wc', .*'stop', 'table3_2'\] \(no leader is registered: `import controllers`, or reinstall "
        r"formation-env so that its 'formation_env.leaders' entry points are installed\), got 'des'",
    ):
        formation_env.FormationConfig(scenario="office")
    with pytest.raises(ValueError, match=r"leader name must be one of \[\].*got 'des'"):
        registry.make_leader("des", None)
