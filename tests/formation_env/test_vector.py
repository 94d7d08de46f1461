"""The vector env: action inputs naming agent and world, seeds, render, failed auto-resets."""

import numpy as np
import pytest

import formation_env

B = 3


@pytest.fixture
def venv():
    v = formation_env.vector_env(B, n_followers=2)
    v.reset(seed=0)
    return v


def zeros():
    return np.zeros((B, 2, 2))


@pytest.mark.parametrize("actions", [None, {"follower_0": np.zeros(2)}, "ab", {1, 2}])
def test_actions_must_be_an_array(venv, actions):
    with pytest.raises(TypeError, match=r"actions must be an array of shape \(3, 2, 2\)"):
        venv.step(actions)


def masked():
    m = np.ma.masked_array(zeros(), mask=False)
    m[2, 1, 0] = np.ma.masked
    return m


def with_dict():
    rows = [[np.zeros(2), np.zeros(2)] for _ in range(B)]
    rows[1][1] = {"v": 1.0}
    return rows


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (masked, ValueError, r"action of agent 'follower_1' in world 2 is a masked array"),
        (with_dict, TypeError, r"action of agent 'follower_1' in world 1 must be 2 real .*dict"),
        (lambda: zeros() + 1j, TypeError, r"agent 'follower_0' in world 0 .*dtype complex128"),
        (lambda: zeros().astype(str), TypeError, r"agent 'follower_0' in world 0 .*dtype <U"),
        (
            lambda: np.zeros((B, 3, 2)),
            ValueError,
            r"must have shape \(3, 2, 2\) \(B, A, 2\), got shape \(3, 3, 2\)",
        ),
        (lambda: [[[0, 0], [0, 0]], [[0, 0]], [[0, 0], [0, 0]]], ValueError, r"got dtype object"),
    ],
)
def test_a_bad_action_names_the_agent_and_world(venv, make, error, match):
    with pytest.raises(error, match=match):
        venv.step(make())
    venv.step(zeros())  # the env is unharmed


def test_a_nan_in_one_of_1024_worlds_is_named_briefly():
    venv = formation_env.vector_env(1024, n_followers=5)
    venv.reset(seed=0)
    acts = np.zeros((1024, 5, 2))
    acts[517, 3, 1] = np.nan
    with pytest.raises(ValueError) as err:
        venv.step(acts)
    assert str(err.value) == "action of agent 'follower_3' in world 517 is not finite: [0.0, nan]"
    acts[9, 0, 0] = np.inf
    with pytest.raises(
        ValueError, match=r"^action of agent 'follower_0' in world 9 .*2 non-finite"
    ):
        venv.step(acts)


def test_a_uint64_seed_does_not_wrap():
    venv = formation_env.vector_env(2, n_followers=1)
    obs, _ = venv.reset(seed=np.uint64(2**64 - 1))
    for b, seed in enumerate([2**64 - 1, 2**64]):  # world 1 gets 2**64, not 0
        single = formation_env.parallel_env(n_followers=1)
        np.testing.assert_array_equal(obs[b, 0], single.reset(seed=seed)[0]["follower_0"])
    zero = formation_env.parallel_env(n_followers=1).reset(seed=0)[0]["follower_0"]
    assert not np.array_equal(obs[1, 0], zero)


@pytest.mark.parametrize("seed", [-1, 2.5, np.float32(1.0), False, 2**128 - 2, "7"])
def test_a_bad_seed_is_named(venv, seed):
    with pytest.raises(ValueError, match=r"seed"):
        venv.reset(seed=seed)
    venv.step(zeros())  # the worlds are as they were


@pytest.mark.parametrize("world", [5, 3, -1, 1.0, True, "0"])
def test_render_names_a_world_out_of_range(world):
    venv = formation_env.vector_env(B, n_followers=1, render_mode="rgb_array")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"world must be an int in \[0, 3\), got"):
        venv.render(world=world)
    assert venv.render(world=np.int64(2)).ndim == 3


def test_an_unmasked_masked_array_is_an_action_array(venv):
    ref = formation_env.vector_env(B, n_followers=2)
    ref.reset(seed=0)
    acts = np.full((B, 2, 2), 0.5)
    a = venv.step(np.ma.masked_array(acts, mask=False))[0]
    np.testing.assert_array_equal(a, ref.step(acts)[0])
