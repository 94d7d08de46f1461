"""Observation features for learned policies, without any RL library installed."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from formation_env.integrations.features import TRACKING_FIELDS, ObsTransform


def _rows(**kw):
    env = formation_env.parallel_env(leader_info="communicated", n_followers=3, **kw)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step({a: np.array([0.4, 0.1], np.float32) for a in env.agents})
    return env, np.stack([obs[a] for a in env.agents])


def _moved(rows, layout, phi, shift):
    """The same rows in a world frame rotated by phi and shifted by shift [m]."""
    out = rows.astype(np.float64).copy()
    c, s = np.cos(phi), np.sin(phi)
    for field in ("pose", "leader_state"):
        f = out[:, layout[field]]
        x, y = f[:, 0].copy(), f[:, 1].copy()
        f[:, 0], f[:, 1] = c * x - s * y + shift[0], s * x + c * y + shift[1]
        f[:, 2] = f[:, 2] + phi
        out[:, layout[field]] = f
    return out


def test_tracking_features_do_not_depend_on_the_world_frame():
    env, rows = _rows()
    tf = ObsTransform.for_env("tracking", env)
    base = tf(rows)
    assert base.shape == (3, len(TRACKING_FIELDS)) and base.dtype == np.float32
    assert tf.space.shape == (len(TRACKING_FIELDS),)
    for phi, shift in ((0.7, (3.0, -2.0)), (-2.5, (-10.0, 4.0))):
        np.testing.assert_allclose(tf(_moved(rows, env.obs_layout, phi, shift)), base, atol=2e-5)
    # the raw world frame does change: the invariance above is the transform's work
    raw = ObsTransform.for_env("raw", env)
    assert not np.allclose(raw(_moved(rows, env.obs_layout, 0.7, (3.0, -2.0))), raw(rows))


def test_raw_features_are_the_observation_and_its_space():
    env, rows = _rows()
    raw = ObsTransform.for_env("raw", env)
    np.testing.assert_array_equal(raw(rows), rows)
    assert raw.space is env.observation_space(env.agents[0])


def test_tracking_without_a_leader_velocity_and_unknown_names_raise():
    env = formation_env.parallel_env(n_followers=2)
    with pytest.raises(ValueError, match="features='tracking' needs the leader's velocity"):
        ObsTransform.for_env("tracking", env)
    with pytest.raises(ValueError, match=r"features must be one of \('raw', 'tracking'\), got 'pixels'"):
        ObsTransform.for_env("pixels", env)
