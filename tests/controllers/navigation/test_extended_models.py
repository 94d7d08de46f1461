"""Finite-difference checks of the extended three-robot models (Eq. 5.5, 5.7, 5.9, 5.11)."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.navigation.extended import (
    ExtendedGains,
    obstacle_dynamic_model,
    obstacle_static_model,
    prioritized_solve,
    three_robot,
    wall_dynamic_model,
    wall_static_command,
    wall_static_model,
)
from formation_env.kinematics import unicycle_step, wrap_angle

DT = 1e-4


def _z_obstacle(p1, p2, p3, o=0.0):
    q = p3.copy()
    q[0] += o * np.cos(q[2])
    q[1] += o * np.sin(q[2])
    g = three_robot(p1, p2, q)
    return np.array([g.d13, g.d23])


def _z_wall(p1, p2, p3, o=0.0):
    q = p3.copy()
    q[0] += o * np.cos(q[2])
    q[1] += o * np.sin(q[2])
    g = three_robot(p1, p2, q)
    return np.array([g.d13, g.d23, g.beta23])


@pytest.fixture
def poses():
    rng = np.random.default_rng(3)
    p1 = np.array([2.0, 1.0, 0.3])
    p2 = np.array([1.0, -1.5, -0.8])
    p3 = np.array([0.0, 0.0, 0.5])
    return p1 + rng.normal(0, 0.05, 3), p2, p3


def test_obstacle_static_model_matches_finite_differences(poses):
    p1, p2, p3 = poses
    u1, u2, u3, o = np.array([0.3, 0.1]), np.array([0.2, -0.2]), np.array([0.25, 0.4]), 0.3
    G, drift, _ = obstacle_static_model(p1, u1, p2, u2, p3, o)
    pred = G @ u3 + drift
    step = lambda p, u: unicycle_step(p, u[0], u[1], DT)  # noqa: E731
    fd = (
        _z_obstacle(step(p1, u1), step(p2, u2), step(p3, u3), o) - _z_obstacle(p1, p2, p3, o)
    ) / DT
    np.testing.assert_allclose(pred, fd, atol=1e-3)


def test_wall_static_model_matches_finite_differences(poses):
    p1, p2, p3 = poses
    u1, v2, u3, o = np.array([0.3, 0.1]), 0.35, np.array([0.25, 0.4]), 0.3
    G, drift, _ = wall_static_model(p1, u1, p2, p3, o)
    pred = G @ np.array([u3[0], u3[1], v2]) + drift
    step = lambda p, u: unicycle_step(p, u[0], u[1], DT)  # noqa: E731
    z0, z1 = _z_wall(p1, p2, p3, o), _z_wall(step(p1, u1), step(p2, [v2, 0.0]), step(p3, u3), o)
    fd = (z1 - z0) / DT
    fd[2] = wrap_angle(z1[2] - z0[2]) / DT
    np.testing.assert_allclose(pred, fd, atol=1e-3)


def _second_difference(f, h=1e-3):
    return (f(h) - 2 * f(0.0) + f(-h)) / h**2, (f(h) - f(-h)) / (2 * h)


def _poly_pose(p0, v0, w0, a, alpha, t):
    """Exact second-order Taylor pose at small t: enough for a central second difference."""
    th = p0[2] + w0 * t + 0.5 * alpha * t**2
    # integrate x', y' = v cos th, v sin th with Simpson on 64 nodes
    s = np.linspace(0.0, t, 65)
    v = v0 + a * s
    ths = p0[2] + w0 * s + 0.5 * alpha * s**2
    from scipy.integrate import simpson

    x = p0[0] + simpson(v * np.cos(ths), x=s)
    y = p0[1] + simpson(v * np.sin(ths), x=s)
    return np.array([x, y, th])


def test_obstacle_dynamic_model_matches_second_differences(poses):
    p1, p2, p3 = poses
    v1, w1, a1, al1 = 0.3, 0.1, 0.05, -0.02
    v2, w2, a2, al2 = 0.2, -0.2, -0.03, 0.04
    xi, w3, a3 = 0.25, 0.4, 0.1
    G, drift, z_dot, _ = obstacle_dynamic_model(
        p1, [v1, w1], [a1, al1], p2, [v2, w2], [a2, al2], p3, xi
    )
    pred = G @ np.array([a3, w3]) + drift

    def z(t):
        return _z_obstacle(
            _poly_pose(p1, v1, w1, a1, al1, t),
            _poly_pose(p2, v2, w2, a2, al2, t),
            _poly_pose(p3, xi, w3, a3, 0.0, t),
        )

    zdd, zd = _second_difference(z)
    np.testing.assert_allclose(z_dot, zd, atol=1e-5)
    np.testing.assert_allclose(pred, zdd, atol=2e-3)


def test_wall_dynamic_model_matches_second_differences(poses):
    p1, p2, p3 = poses
    v1, w1, a1, al1 = 0.3, 0.1, 0.05, -0.02
    v2, a2 = 0.35, -0.1
    xi, w3, a3 = 0.25, 0.4, 0.1
    G, drift, z_dot, _ = wall_dynamic_model(p1, [v1, w1], [a1, al1], p2, v2, p3, xi)
    pred = G @ np.array([a3, w3, a2]) + drift

    def z(t):
        return _z_wall(
            _poly_pose(p1, v1, w1, a1, al1, t),
            _poly_pose(p2, v2, 0.0, a2, 0.0, t),
            _poly_pose(p3, xi, w3, a3, 0.0, t),
        )

    zdd, zd = _second_difference(z)
    np.testing.assert_allclose(z_dot, zd, atol=1e-5)
    np.testing.assert_allclose(pred, zdd, atol=2e-3)


def test_prioritized_solve_equals_inverse_when_regular():
    rng = np.random.default_rng(0)
    G = rng.normal(size=(5, 3, 3)) + 2 * np.eye(3)
    rhs = rng.normal(size=(5, 3))
    u = prioritized_solve(G, rhs, 1, 1e-6)
    np.testing.assert_allclose(u, np.linalg.solve(G, rhs[..., None])[..., 0], atol=1e-6)


def test_wall_law_is_finite_when_leader_abeam_perpendicular_to_wall():
    """The singular case of Eq. 5.7: leader abeam, the line leader-follower normal to the wall."""
    gains = ExtendedGains()
    o = gains.offset
    p3 = np.array([0.0, -o * 0.0, 0.0])
    p1 = np.array([0.0, -1.0 + 0.0, 0.0]) + np.array([o, 0.0, 0.0])  # abeam of the offset point
    p2 = np.array([o, 0.6, 0.0])  # wall point on the left, heading along the wall
    G, _, _ = wall_static_model(p1, [0.3, 0.0], p2, p3, o)
    assert abs(np.linalg.det(G)) < 1e-9
    v3, w3, v2 = wall_static_command(p1, [0.3, 0.0], p2, p3, [1.5, 0.6, -np.pi / 2], gains)
    assert np.all(np.isfinite([v3, w3, v2]))
    # the primary task (d23, β23) is met exactly: the wall rows of ż equal c (z^d − z)
    G, drift, g = wall_static_model(p1, [0.3, 0.0], p2, p3, o)
    zdot = G @ np.array([v3, w3, v2]) + drift
    np.testing.assert_allclose(zdot[1], gains.c * (0.6 - g.d23), atol=1e-9)
    np.testing.assert_allclose(zdot[2], gains.c * wrap_angle(-np.pi / 2 - g.beta23), atol=1e-9)
