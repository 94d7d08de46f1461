"""Leader model (Eqs. 4.1–4.2): Jacobians against finite differences, noise, wrapping."""

from __future__ import annotations

import numpy as np
import pytest

from estimators.models import (
    LeaderNoise,
    leader_model,
    measurement_jacobian,
    measurement_model,
    noise_map,
    process_covariance,
    process_jacobian,
    process_model,
)
from formation_env.kinematics import unicycle_step
from formation_env.leader_state import OMEGA, POSE, THETA, V, X, Y

RNG = np.random.default_rng(42)
STATES = np.column_stack(
    [
        RNG.uniform(-5, 5, 20),
        RNG.uniform(-5, 5, 20),
        RNG.uniform(-3.0, 3.0, 20),
        RNG.uniform(0.1, 0.5, 20),
        RNG.uniform(-0.2, 0.2, 20),
    ]
)
POSES = np.column_stack(
    [RNG.uniform(-5, 5, 20) + 8.0, RNG.uniform(-5, 5, 20), RNG.uniform(-3, 3, 20)]
)


def _fd_jacobian(fun, x, angles, eps=1e-6):
    cols = []
    for i in range(x.shape[-1]):
        e = np.zeros(x.shape[-1])
        e[i] = eps
        d = fun(x + e) - fun(x - e)
        d[..., angles] = np.angle(np.exp(1j * d[..., angles]))  # wrap angle differences
        cols.append(d / (2 * eps))
    return np.stack(cols, axis=-1)


def test_process_jacobian_matches_finite_differences():
    G = process_jacobian(STATES, 0.5)
    G_fd = _fd_jacobian(lambda x: process_model(x, 0.5), STATES, [THETA])
    np.testing.assert_allclose(G, G_fd, atol=1e-8)


def test_measurement_jacobian_matches_finite_differences():
    H = measurement_jacobian(STATES, POSES)
    H_fd = _fd_jacobian(lambda x: measurement_model(x, POSES), STATES, [1, 2])
    np.testing.assert_allclose(H, H_fd, atol=1e-7)


def test_process_model_is_second_order_unicycle():
    # Eq. 4.1 is the 2nd-order Taylor series of the exact arc: error O(dt³).
    pose = STATES[:, POSE]
    exact = unicycle_step(pose, STATES[:, V], STATES[:, OMEGA], 0.5)
    approx = process_model(STATES, 0.5)[:, POSE]
    err = np.abs(exact - approx)
    assert err.max() < 0.5**3 * 0.5 * 0.2**2  # v ω² dt³ / 6-ish bound, generous
    assert err.max() > 0.0


def test_process_covariance_is_w_sigma_wT():
    W = noise_map(STATES, 0.5)
    Q = process_covariance(STATES, 0.5, 0.02, 0.03)
    np.testing.assert_allclose(Q, W @ np.diag([0.02**2, 0.03**2]) @ W.swapaxes(-1, -2))
    assert W[0, X, 0] == pytest.approx(0.5 * np.cos(STATES[0, THETA]) * 0.25)
    assert W[0, Y, 0] == pytest.approx(0.5 * np.sin(STATES[0, THETA]) * 0.25)  # p_v, not p_ω
    mdl = leader_model("thesis")
    np.testing.assert_allclose(
        mdl.Q(STATES, 0.5), process_covariance(STATES, 0.5, 0.003, np.deg2rad(0.1))
    )


def test_measurement_is_in_follower_frame_and_wrapped():
    x = np.array([1.0, 1.0, -3.0, 0.3, 0.0])
    z = measurement_model(x, np.array([0.0, 0.0, np.pi / 2]))
    assert z[0] == pytest.approx(np.sqrt(2))
    assert z[1] == pytest.approx(np.pi / 4 - np.pi / 2)
    assert z[2] == pytest.approx(-3.0 - np.pi / 2 + 2 * np.pi)
    assert measurement_model(np.broadcast_to(x, (4, 2, 5)), np.zeros(3)).shape == (4, 2, 3)


def test_noise_presets_and_validation():
    assert leader_model("tuned").R_sqrt[0, 0] == 0.1
    with pytest.raises(ValueError, match="noise must be a LeaderNoise or one of"):
        leader_model("loud")
    with pytest.raises(ValueError, match=r"LeaderNoise.range_std must be a finite float > 0"):
        LeaderNoise(range_std=-1.0)


def test_unscented_transform_is_one_function_for_hooks_compiled_and_square_root():
    """The compiled default, the hook path (filterpy's mean/residual hooks) and the
    square-root form give the same moments; P = Σ W^c ΔY ΔYᵀ + N by hand; a negative
    centre weight downdates."""
    from estimators.sigma_points import merwe_set, points, unscented_transform

    mdl = leader_model("tuned")
    S = np.linalg.cholesky(np.diag([0.3, 0.3, 0.4, 0.1, 0.05]) ** 2)
    for alpha in (1.0, 0.5):  # W^c_0 > 0, < 0
        sp = merwe_set(5, alpha, 2.0, 0.0)
        Y = mdl.fx(points(STATES[:4], np.broadcast_to(S, (4, 5, 5)), sp), 0.5)
        Q = mdl.Q(STATES[:4], 0.5)
        x, P, D = unscented_transform(Y, sp.Wm, sp.Wc, Q, angles=mdl.x_angles)
        xh, Ph, Dh = unscented_transform(
            Y, sp.Wm, sp.Wc, Q, mean_fn=mdl.x_mean, residual_fn=mdl.x_residual
        )
        np.testing.assert_allclose(xh, x, atol=1e-12)
        np.testing.assert_allclose(Ph, P, atol=1e-12)
        ref = np.einsum("k,bki,bkj->bij", sp.Wc, D, D) + Q
        np.testing.assert_allclose(P, ref, atol=1e-12)
        assert np.all(np.abs(D[..., THETA]) <= np.pi)
        xs, Ss, _ = unscented_transform(
            Y, sp.Wm, sp.Wc, mdl.Q_sqrt(STATES[:4], 0.5), angles=mdl.x_angles, square_root=True
        )
        np.testing.assert_allclose(xs, x, atol=1e-12)
        np.testing.assert_allclose(Ss @ Ss.swapaxes(-1, -2), P, atol=1e-12)
        assert np.allclose(np.triu(Ss, 1), 0.0)
