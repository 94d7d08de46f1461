"""SPPF pieces: batched systematic resampling and the moment-preserving kernels."""

from __future__ import annotations

import numpy as np
import pytest

import estimators
from estimators.sppf import systematic_resample
from formation_env.leader_state import X, Y


def test_systematic_resample_counts_and_shapes():
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(50), size=(3, 4))  # (3, 4, 50)
    idx = systematic_resample(np.log(w), rng)
    assert idx.shape == (3, 4, 50) and idx.min() >= 0 and idx.max() < 50
    counts = np.apply_along_axis(np.bincount, -1, idx, minlength=50)
    assert np.all(np.abs(counts - 50 * w) < 1.0 + 1e-9)  # systematic: within one of N w
    one = np.full(50, -np.inf)
    one[7] = 0.0
    assert np.all(systematic_resample(one[None], rng) == 7)
    uniform = systematic_resample(np.full((2, 50), -np.log(50)), rng)
    assert np.array_equal(uniform, np.tile(np.arange(50), (2, 1)))


def test_systematic_resample_uses_the_given_generator():
    lw = np.log(np.random.default_rng(1).dirichlet(np.ones(20), size=8))
    before = np.random.get_state()[1].copy()  # noqa: NPY002 - checking the legacy global RNG
    a = systematic_resample(lw, np.random.default_rng(5))
    b = systematic_resample(lw, np.random.default_rng(5))
    assert np.array_equal(a, b)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002 - untouched


def test_regularized_mixture_keeps_the_cloud_moments():
    f = estimators.make_filter("sppf", n_particles=400, rng=3, regularization="liu_west")
    rng = np.random.default_rng(2)
    x = rng.normal([1.0, 2.0, 0.4, 0.3, 0.05], [0.05, 0.02, 0.3, 0.2, 0.1], size=(2, 400, 5))
    lw = np.log(rng.dirichlet(np.ones(400) * 5, size=2))
    w = np.exp(lw)
    m = np.einsum("bk,bkn->bn", w, x)
    d = x - m[:, None]
    cov = np.einsum("bk,bki,bkj->bij", w, d, d)
    b = f._regularize(x, lw, systematic_resample(lw, rng))
    np.testing.assert_allclose(b.weights, 1 / 400)
    np.testing.assert_allclose(b.mean, m, atol=0.03)  # resampling noise only
    var, var0 = np.diagonal(b.cov, 0, 1, 2), np.diagonal(cov, 0, 1, 2)
    np.testing.assert_allclose(var, var0, rtol=0.25)
    corr = b.cov / np.sqrt(var[:, :, None] * var[:, None, :])
    corr0 = cov / np.sqrt(var0[:, :, None] * var0[:, None, :])
    np.testing.assert_allclose(corr, corr0, atol=0.15)


def test_bandwidth_and_particle_count_are_checked():
    with pytest.raises(ValueError, match=r"bandwidth must be in \(0, 1\)"):
        estimators.make_filter("sppf", bandwidth=1.5)
    with pytest.raises(ValueError, match="regularization must be 'none' or 'liu_west'"):
        estimators.make_filter("sppf", regularization="roughen")
    with pytest.raises(ValueError, match="n_particles must be an int >= 2"):
        estimators.make_filter("sppf", n_particles=1)


def test_liu_west_sppf_matches_the_kalman_filter_on_a_linear_model():
    from test_linear_gaussian import LINEAR, _data

    zs = _data(steps=30, batch=24, seed=1)
    P0 = np.diag([0.5, 0.5, 0.3, 0.3]) ** 2
    m0 = np.tile([0.1, 0.9, 0.4, 0.0], (24, 1))
    kf = estimators.make_filter("ekf", model=LINEAR)
    pf = estimators.make_filter("sppf", model=LINEAR, n_particles=200, regularization="liu_west")
    bk, bp = kf.initial_belief(m0, P0), pf.initial_belief(m0, P0)
    for k in range(30):
        bk = kf.update(kf.predict(bk), zs[:, k])
        bp = pf.update(pf.predict(bp), zs[:, k])
    ratio = (bp.var / bk.var).mean(0)
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio
    assert np.mean(np.abs(bp.mean - bk.mean) / np.sqrt(bk.var)) < 0.3


def test_default_sppf_survives_the_thesis_noise_on_a_manoeuvring_leader():
    """vd_wd at σ 0.003 m/s², 0.1°/s²: the model is ~15σ overconfident about v."""
    from estimators.models import leader_model
    from formation_env.kinematics import unicycle_step

    B, K, dt = 4, 200, 0.5
    rng = np.random.default_rng(0)
    mdl = leader_model("thesis")
    pose, truth, fps = np.zeros((B, 3)), [], []
    for k in range(K):
        t = k * dt
        v = 0.3 + 0.1 * np.sin(2 * np.pi * t / 45)
        w = 0.08 * np.sin(2 * np.pi * t / 60) + 0.03 * np.sin(2 * np.pi * t / 23)
        pose = unicycle_step(pose, v, w, dt)
        th = pose[:, 2]
        off = np.stack([-1.5 * np.cos(th) + np.sin(th), -1.5 * np.sin(th) - np.cos(th)], -1)
        fps.append(np.column_stack([pose[:, :2] + off, th - 0.1]))
        truth.append(np.column_stack([pose, np.full(B, v), np.full(B, w)]))
    truth, fp = np.stack(truth, 1), np.stack(fps, 1)
    z = mdl.hx(truth, fp) + rng.standard_normal((B, K, 3)) * np.diag(mdl.R_sqrt)
    f = estimators.make_filter("sppf", noise="thesis")
    b = f.initial_belief(truth[:, 0], np.diag([0.2, 0.2, 0.1, 0.05, 0.02]) ** 2)
    errs = []
    for k in range(K):
        b = f.update(f.predict(b) if k else b, z[:, k], fp[:, k])
        errs.append(mdl.x_residual(b.mean, truth[:, k]))
    e = np.array(errs)[40:]
    assert np.sqrt(np.mean(e[..., X] ** 2 + e[..., Y] ** 2)) < 0.25
