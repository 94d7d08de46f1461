"""The parallel env's step and reset inputs."""

import numpy as np
import pytest

import formation_env


@pytest.fixture
def env():
    e = formation_env.parallel_env(n_followers=2)
    e.reset(seed=0)
    return e


@pytest.mark.parametrize("actions", [None, [np.zeros(2)] * 2, np.zeros((2, 2)), "ab", 3.0])
def test_actions_must_be_a_dict(env, actions):
    with pytest.raises(TypeError, match=r"actions must be a dict mapping each agent name"):
        env.step(actions)


@pytest.mark.parametrize(
    ("act", "error", "match"),
    [
        (1 + 2j, TypeError, r"must be 2 real numbers .*got dtype complex128"),
        (np.array([0.5 + 1j, 0.0]), TypeError, r"got dtype complex128"),
        (np.complex64(1.0), TypeError, r"got dtype complex64"),
        (np.array([0.5, 0.0], dtype=complex), TypeError, r"got dtype complex128"),
        ({"v": 1.0}, TypeError, r"got dict"),
        ({0.1, 0.2}, TypeError, r"got set"),
        ("0.1 0.2", TypeError, r"got str"),
        (None, TypeError, r"got NoneType"),
        ([0.1, None], TypeError, r"got dtype object"),
        ([0.1, [0.2, 0.3]], ValueError, r"must have shape \(2,\)"),
        (np.ma.masked_array([0.1, 0.2], mask=[0, 1]), ValueError, r"masked array with masked"),
        (np.zeros(3), ValueError, r"must have shape \(2,\), got shape \(3,\)"),
    ],
)
def test_a_bad_action_names_the_agent(env, act, error, match):
    acts = {"follower_0": np.zeros(2), "follower_1": act}
    with pytest.raises(error, match=r"action of agent 'follower_1' .*" + match):
        env.step(acts)
    env.step({"follower_0": np.zeros(2), "follower_1": np.zeros(2)})  # the env is unharmed


def test_an_unmasked_masked_array_and_other_real_dtypes_are_actions(env):
    ref = formation_env.parallel_env(n_followers=2)
    ref.reset(seed=0)
    a = env.step(
        {
            "follower_0": np.ma.masked_array([0.25, -0.5], mask=[0, 0]),
            "follower_1": np.array([1, 0], dtype=np.int8),
        }
    )[0]
    b = ref.step({"follower_0": np.array([0.25, -0.5]), "follower_1": np.array([1.0, 0.0])})[0]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("seed", [-1, 2.0, np.float64(3.0), True, 2**128, "1"])
def test_a_bad_seed_is_named(env, seed):
    with pytest.raises(ValueError, match=r"seed must be None or an int in \[0, 2\*\*128\)"):
        env.reset(seed=seed)


def test_numpy_and_large_int_seeds_are_seeds():
    a, b = formation_env.parallel_env(), formation_env.parallel_env()
    np.testing.assert_array_equal(
        a.reset(seed=np.uint64(2**64 - 1))[0]["follower_0"],
        b.reset(seed=2**64 - 1)[0]["follower_0"],
    )
    a.reset(seed=2**128 - 1)
