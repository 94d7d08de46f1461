"""Leader callables: every accepted return form, and errors that name the policy."""

import numpy as np
import pytest

import formation_env

# per-world commands small enough to be applied in one step (a_max dt = 0.03, α_max dt = 0.08)
V = np.array([0.01, 0.02, 0.005])
W = np.array([0.02, -0.03, 0.07])


def applied(leader, B):
    """The leader's applied (v, ω) of every world after one step, shape (B, 2)."""
    venv = formation_env.vector_env(B, leader=leader, n_followers=1, motion_noise=False)
    venv.reset(seed=0)
    venv.step(np.zeros((B, 1, 2)))
    return venv.sim.vel[:, 0]


@pytest.mark.parametrize("B", [1, 2, 3])
def test_every_return_form_gives_each_world_its_own_command(B):
    v, w = V[:B], W[:B]
    rows = applied(lambda s, t: np.column_stack([v, w]), B)  # (B, 2): one row per world
    np.testing.assert_allclose(rows, np.column_stack([v, w]), atol=1e-15)
    np.testing.assert_allclose(applied(lambda s, t: (v, w), B), rows, atol=1e-15)
    np.testing.assert_allclose(applied(lambda s, t: [v, list(w)], B), rows, atol=1e-15)
    same = applied(lambda s, t: np.array([0.01, 0.02]), B)  # (2,): one command for all
    np.testing.assert_allclose(same, np.tile([0.01, 0.02], (B, 1)), atol=1e-15)


def my_leader(state, t):
    return my_leader.out


@pytest.mark.parametrize(
    ("out", "error", "match"),
    [
        (0.5, TypeError, r"must return \(v, omega\).*got float 0.5"),
        (None, TypeError, r"must return \(v, omega\).*got NoneType None"),
        ((0.1, 0.2, 0.3), TypeError, r"got tuple of length 3"),
        ("ab", TypeError, r"got str 'ab'"),
        (np.zeros(3), ValueError, r"got an array of shape \(3,\)"),
        (np.zeros((2, 3)), ValueError, r"got an array of shape \(2, 3\)"),
        ((np.zeros(4), 0.0), ValueError, r"returned v of shape \(4,\), which does not broadcast"),
        ((0.1, 1j), TypeError, r"returned omega of type complex .*it must be real numbers"),
        ((0.1, None), TypeError, r"returned omega of type NoneType"),
        ((np.nan, 0.0), ValueError, r"returned a non-finite \(v, omega\) command"),
        (np.ma.masked_array([0.1, 0.2], mask=[0, 1]), TypeError, r"returned a masked array"),
    ],
)
def test_a_wrong_return_names_the_leader_policy(out, error, match):
    my_leader.out = out
    env = formation_env.parallel_env(leader=my_leader, n_followers=1)
    env.reset(seed=0)
    with pytest.raises(error, match=r"leader policy 'my_leader' .*" + match):
        env.step({"follower_0": np.zeros(2)})
