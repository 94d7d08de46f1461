"""Kinematics: exact arcs, curvature-preserving scaling, acceleration limits."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from formation_env.kinematics import limit_acceleration, scale_velocity, unicycle_step, wrap_angle


def test_constant_command_traces_the_analytic_circle():
    v, w, dt = 0.3, 0.05, 0.1
    pose = np.zeros(3)
    radius = v / w
    centre = np.array([0.0, radius])
    for k in range(1, 2001):
        pose = unicycle_step(pose, v, w, dt)
        theta = w * dt * k
        expected = centre + radius * np.array([np.sin(theta), -np.cos(theta)])
        np.testing.assert_allclose(pose[:2], expected, atol=1e-9)
        assert np.hypot(*(pose[:2] - centre)) == pytest.approx(radius, abs=1e-9)


def test_straight_line_limit_and_batch_shapes():
    pose = np.zeros((4, 7, 3))
    out = unicycle_step(pose, np.full((4, 7), 0.5), np.zeros((4, 7)), 2.0)
    np.testing.assert_allclose(out[..., 0], 1.0)
    np.testing.assert_allclose(out[..., 1:], 0.0)
    tiny = unicycle_step(np.zeros(3), 0.5, 1e-12, 2.0)
    np.testing.assert_allclose(tiny, [1.0, 1e-12 * 2.0 * 0.5, 2e-12], atol=1e-15)


@given(st.floats(-5, 5), st.floats(-5, 5))
def test_scaling_keeps_curvature_and_limits(v, w):
    vs, ws = scale_velocity(v, w, 0.6, 0.75)
    assert abs(vs) <= 0.6 + 1e-12 and abs(ws) <= 0.75 + 1e-12
    assert np.isclose(vs * w, ws * v, atol=1e-12)  # same curvature ω/v
    if abs(v) <= 0.6 and abs(w) <= 0.75:
        assert (vs, ws) == (v, w)


def test_acceleration_limits_hold():
    v, w = np.zeros(3), np.zeros(3)
    cmd_v, cmd_w = np.array([0.6, -0.6, 0.01]), np.array([0.75, -0.75, 0.0])
    for _ in range(30):
        nv, nw = limit_acceleration(v, w, cmd_v, cmd_w, 0.3, 0.8, 0.1)
        assert np.all(np.abs(nv - v) <= 0.03 + 1e-12)
        assert np.all(np.abs(nw - w) <= 0.08 + 1e-12)
        v, w = nv, nw
    np.testing.assert_allclose(v, cmd_v)
    np.testing.assert_allclose(w, cmd_w)


def test_wrap_angle_range():
    a = np.array([np.pi, -np.pi, 3 * np.pi, 0.1, -0.1, 7.0, -7.0])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert w[0] == pytest.approx(np.pi) and w[1] == pytest.approx(np.pi)
