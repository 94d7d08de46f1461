"""Policy specs of the benchmark: parsing, experts behind a filter, SB3 models with their
saved normalisation, importable factories, and errors that list the known kinds."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.policies import make_policy, parse_spec
from formation_env.integrations.features import ObsTransform
from formation_env.tasks import get_task
from formation_env.vector import FormationVectorEnv


@pytest.mark.parametrize(
    ("spec", "parsed"),
    [
        ("random", ("random", "")),
        ("expert:hybrid@ekf", ("expert", "hybrid@ekf")),
        ("sb3:models/a.zip", ("sb3", "models/a.zip")),
        ("shielded:expert:des", ("shielded", "expert:des")),
        ("my.pkg:make", ("callable", "my.pkg:make")),
    ],
)
def test_specs_parse_into_kind_and_argument(spec, parsed):
    assert parse_spec(spec) == parsed


@pytest.mark.parametrize("spec", ["", "expert", "expert:", "sb3", "1a:b", "a-b:c", "a:b/c"])
def test_malformed_specs_list_the_known_kinds(spec):
    with pytest.raises(ValueError, match=r"unknown policy .*known policies: 'random', "
                       r"'expert:NAME', 'expert:NAME@FILTER', 'sb3:PATH', 'torchrl:PATH', 'shielded:SPEC' and "
                       r"'MODULE:CALLABLE'"):
        parse_spec(spec)


def _keep_env(task: str = "keep_measured", B: int = 2) -> FormationVectorEnv:
    return FormationVectorEnv(B, **{**get_task(task).env_config(), "max_cycles": 20})


def test_an_expert_at_a_filter_observes_through_the_estimator():
    from estimators.wrappers import VectorLeaderStateEstimator

    base = _keep_env()
    env, policy = make_policy("expert:hybrid@ekf", base)
    assert isinstance(env, VectorLeaderStateEstimator) and env.env is base
    obs, _ = env.reset(seed=1_000_000)
    act = policy.act(obs, None)
    assert act.shape == (2, 5, 2) and np.isfinite(act).all()
    assert make_policy("expert:hybrid", base)[0] is base
    with pytest.raises(ValueError, match=r"filter must be one of \[.*'ekf'.*\], got 'kalman'"):
        make_policy("expert:hybrid@kalman", base)
    with pytest.raises(ValueError, match=r"expert must be one of \[.*'hybrid'.*\], got 'pid'"):
        make_policy("expert:pid", base)


def test_random_is_seeded_and_bounded():
    env = _keep_env("keep")
    obs, _ = env.reset(seed=1_000_000)
    a = make_policy("random", env, seed=3)[1].act(obs, None)
    b = make_policy("random", env, seed=3)[1].act(obs, None)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (2, 5, 2) and np.abs(a).max() <= 1.0


def test_an_sb3_model_acts_on_its_saved_normalisation(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from formation_env.integrations.sb3 import NormalizedTransform, SB3Policy, save_metadata

    env = _keep_env("keep")
    F = ObsTransform.for_env("raw", env).space.shape[0]
    mean, var = np.linspace(-1.0, 1.0, F), np.full(F, 4.0)
    import gymnasium

    space = gymnasium.spaces.Box(-10.0, 10.0, (F,), np.float32)
    model = PPO("MlpPolicy", _Dummy(space), n_steps=8, batch_size=8, seed=0, device="cpu")
    path = tmp_path / "m.zip"
    model.save(str(path))
    save_metadata(path, {"algo": "PPO", "features": "raw", "estimator": None,
                         "obs_norm": {"mean": list(mean), "var": list(var), "clip": 10.0,
                                      "epsilon": 1e-8}})
    env2, policy = make_policy(f"sb3:{path}", env)
    assert env2 is env
    obs, _ = env.reset(seed=1_000_000)
    x = np.clip((obs.reshape(-1, F) - mean) / np.sqrt(var + 1e-8), -10, 10).astype(np.float32)
    want, _ = model.predict(x, deterministic=True)
    np.testing.assert_allclose(policy.act(obs, None).reshape(-1, 2), np.clip(want, -1, 1),
                               rtol=1e-5, atol=1e-6)
    loaded = SB3Policy.load(path, env)
    assert isinstance(loaded.transform, NormalizedTransform)
    with pytest.raises(ValueError, match=rf"obs_norm mean and var must have shape \({F},\)"):
        NormalizedTransform(ObsTransform.for_env("raw", env), mean[:-1], var[:-1])
    with pytest.raises(ValueError, match="no file"):
        make_policy(f"sb3:{tmp_path / 'missing.zip'}", env)


class _Dummy:
    """The smallest Gymnasium env SB3 accepts for building (never stepped)."""

    def __new__(cls, space):
        import gymnasium

        class Env(gymnasium.Env):
            observation_space = space
            action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

            def reset(self, *, seed=None, options=None):
                return np.zeros(space.shape, np.float32), {}

            def step(self, action):
                return np.zeros(space.shape, np.float32), 0.0, True, False, {}

        return Env()


def test_an_importable_factory_is_a_policy(tmp_path, monkeypatch):
    (tmp_path / "my_policies.py").write_text(
        "import numpy as np\n"
        "def brake(env):\n"
        "    return lambda obs: -np.ones((*obs.shape[:2], 2))\n"
        "class Hold:\n"
        "    def __init__(self, env):\n"
        "        self.resets = 0\n"
        "    def reset(self):\n"
        "        self.resets += 1\n"
        "    def act_batch(self, obs, done=None):\n"
        "        return np.zeros((*obs.shape[:2], 2))\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    env = _keep_env("keep")
    obs, _ = env.reset(seed=1_000_000)
    np.testing.assert_array_equal(make_policy("my_policies:brake", env)[1].act(obs, None), -1.0)
    np.testing.assert_array_equal(make_policy("my_policies:Hold", env)[1].act(obs, None), 0.0)
    with pytest.raises(ValueError, match="cannot import 'nope' from 'my_policies'"):
        make_policy("my_policies:nope", env)
