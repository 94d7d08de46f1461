"""Finite-difference checks of the pair models against simulated trajectories.

Eq. 3.15 (pair kinematics), Eq. 3.17 (static model of the offset point) and Eq. 3.21
(the dynamic model's z̈), each against leader and follower trajectories integrated with
``unicycle_step``.
"""

from __future__ import annotations

import numpy as np

from controllers.dynamic_fl import dynamic_model
from controllers.static_fl import offset_point
from formation_env.geometry import formation_geometry, pair_kinematics
from formation_env.kinematics import unicycle_step

H = 1e-3  # finite-difference step [s]


def _trajectory(pose, vel, n, h, sub=10):
    """Poses at t = k h for a robot with velocities ``vel(t) -> (v, w)`` (midpoint rule)."""
    out = [np.asarray(pose, dtype=float)]
    p = out[0]
    for k in range(n - 1):
        for j in range(sub):
            v, w = vel((k + (j + 0.5) / sub) * h)
            p = unicycle_step(p, v, w, h / sub)
        out.append(p)
    return np.array(out)


def _leader(t):
    return 0.3 + 0.05 * t, 0.1 + 0.2 * t  # a_l = 0.05, α_l = 0.2


def _follower(t):
    return 0.25 - 0.1 * t, -0.3  # a_s = −0.1, ω_s = −0.3


def _series(lead, foll):
    d, beta, theta_ls, gamma = formation_geometry(lead, foll)
    return d, np.unwrap(beta), np.unwrap(theta_ls), gamma


def test_pair_kinematics_eq_3_15() -> None:
    lead = _trajectory([0.0, 0.0, 0.2], _leader, 3, H)
    foll = _trajectory([-1.0, 0.8, -0.4], _follower, 3, H)
    d, beta, theta, gamma = _series(lead, foll)
    fd = np.array([(x[2] - x[0]) / (2 * H) for x in (d, beta, theta)])
    v_l, w_l = _leader(H)
    v_s, w_s = _follower(H)
    model = pair_kinematics(d[1], beta[1], gamma[1], v_l, w_l, v_s, w_s)
    np.testing.assert_allclose(fd, model, atol=1e-6)


def test_static_model_with_offset_point_eq_3_17() -> None:
    o = 0.3
    lead = _trajectory([0.0, 0.0, 0.2], _leader, 3, H)
    foll = _trajectory([-1.0, 0.8, -0.4], _follower, 3, H)
    d, beta, _, gamma = _series(lead, offset_point(foll, o))
    z_dot = np.array([(x[2] - x[0]) / (2 * H) for x in (d, beta)])
    v_l, w_l = _leader(H)
    v_s, w_s = _follower(H)
    c, s, cb, sb = np.cos(gamma[1]), np.sin(gamma[1]), np.cos(beta[1]), np.sin(beta[1])
    G1 = np.array([[c, o * s], [-s / d[1], o * c / d[1]]])  # Eq. (3.17)
    F1 = np.array([[-cb, 0.0], [sb / d[1], -1.0]])
    np.testing.assert_allclose(z_dot, G1 @ [v_s, w_s] + F1 @ [v_l, w_l], atol=1e-6)
    # without the offset the same matrices are wrong: the test can fail
    d0, b0, _, _ = _series(lead, foll)
    z0 = np.array([(x[2] - x[0]) / (2 * H) for x in (d0, b0)])
    assert np.max(np.abs(z0 - (G1 @ [v_s, w_s] + F1 @ [v_l, w_l]))) > 1e-2


def test_dynamic_model_z_ddot_eq_3_21() -> None:
    h = 1e-2
    lead = _trajectory([0.0, 0.0, 0.2], _leader, 3, h, sub=200)
    foll = _trajectory([-1.0, 0.8, -0.4], _follower, 3, h, sub=200)
    d, beta, _, gamma = _series(lead, foll)
    z_ddot = np.array([(x[2] - 2 * x[1] + x[0]) / h**2 for x in (d, beta)])
    z_dot_fd = np.array([(x[2] - x[0]) / (2 * h) for x in (d, beta)])
    v_l, w_l = _leader(h)
    xi, w_s = _follower(h)
    G2, F2, L, z_dot = dynamic_model(d[1], beta[1], gamma[1], xi, v_l, w_l, 0.2)
    np.testing.assert_allclose(z_dot, z_dot_fd, atol=1e-4)
    model = G2 @ [-0.1, w_s] + F2 @ [0.05, w_l] + L  # Eq. (3.21)
    np.testing.assert_allclose(z_ddot, model, atol=1e-4)
    # dropping the ω̇_l term breaks it
    assert abs((model[1] + 0.2) - z_ddot[1]) > 0.1
