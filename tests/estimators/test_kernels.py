"""The compiled SRUKF path equals the numpy path on the same data (to 1e-10)."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
from leader_scenario import initial_guess, simulate_vc_wc

import estimators
from estimators import srukf
from estimators.linalg import cholesky_ok, cholupdate, cholupdate_into, tria, tria_into
from estimators.models import LeaderModel, StateSpaceModel, leader_model

PARAMS = [
    {"posterior": "qr"},  # the wrappers' default
    {"posterior": "downdate"},
    {"posterior": "qr", "alpha": 0.5},  # W_0^c < 0: a Cholesky downdate in every QR step
    {"posterior": "downdate", "alpha": 0.2, "beta": 2.0, "kappa": 1.0},
]


def _pair(noise: str = "thesis", **params):
    return tuple(
        estimators.make_filter("srukf", noise=noise, kernel=k, **params) for k in ("numpy", "numba")
    )


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: "-".join(map(str, p.values())))
def test_compiled_equals_numpy_path(params):
    truth, fp, z = simulate_vc_wc(steps=120, batch=5, seed=7, theta0=2.6)  # crosses ±π
    mask = np.random.default_rng(3).random(z.shape[:2]) > 0.25  # some steps unseen
    mask[:, 0] = True
    ours, compiled = _pair(**params)
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    a, b = ours.initial_belief(mean0, cov0), compiled.initial_belief(mean0, cov0)
    for k in range(z.shape[1]):
        if k:
            a, b = ours.predict(a), compiled.predict(b)
        a, ia = ours.update_with_innovation(a, z[:, k], fp[:, k], mask=mask[:, k])
        b, ib = compiled.update_with_innovation(b, z[:, k], fp[:, k], mask=mask[:, k])
        for x, y in ((a.mean, b.mean), (a.chol, b.chol), (a.cov, b.cov), (ia.nu, ib.nu)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ia.S, ib.S, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ia.nis, ib.nis, rtol=1e-9)
        assert np.array_equal(ia.mask, ib.mask)
    assert np.allclose(np.triu(b.chol, 1), 0.0)


@pytest.mark.parametrize("shape", [(), (2, 3)])
def test_compiled_path_keeps_the_batch_shape(shape):
    ours, compiled = _pair(noise="tuned", posterior="qr")
    mean = np.broadcast_to([2.0, 1.0, 0.4, 0.3, 0.05], (*shape, 5))
    z = leader_model("tuned").hx(mean, np.zeros(3)) + 0.03
    a, b = (
        ours.initial_belief(mean, np.eye(5) * 0.02),
        compiled.initial_belief(mean, np.eye(5) * 0.02),
    )
    for _ in range(3):
        a, b = (
            ours.update(ours.predict(a), z, np.zeros(3)),
            compiled.update(compiled.predict(b), z, np.zeros(3)),
        )
    assert b.mean.shape == (*shape, 5) and b.chol.shape == b.cov.shape == (*shape, 5, 5)
    np.testing.assert_allclose(a.mean, b.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.cov, b.cov, rtol=0, atol=1e-12)


def test_auto_compiles_the_leader_model_only(monkeypatch):
    calls = []
    real = srukf.srukf_predict
    monkeypatch.setattr(srukf, "srukf_predict", lambda *a: calls.append(a[0].shape[0]) or real(*a))
    f = estimators.make_filter("srukf")
    for batch in (5, 1024):
        f.predict(f.initial_belief(np.zeros((batch, 5)), np.eye(5)))
    assert calls == [5, 1024]
    forced = estimators.make_filter("srukf", kernel="numpy")
    forced.predict(forced.initial_belief(np.zeros((7, 5)), np.eye(5)))
    assert calls == [5, 1024]  # numpy forced: not compiled
    assert estimators.make_filter("srukf", kernel="numpy")._compiled is None


def test_kernel_option_is_checked():
    with pytest.raises(ValueError, match="kernel must be 'auto', 'numpy' or 'numba'"):
        estimators.make_filter("srukf", kernel="cuda")
    mdl = leader_model("tuned")
    other = mdl.with_changes(x_mean_fn=lambda Y, W: W @ Y)
    assert type(other) is StateSpaceModel
    with pytest.raises(TypeError, match=r"no field\(s\) \['fxx'\]"):
        mdl.with_changes(fxx=None)
    with pytest.raises(TypeError):  # the leader model's equations cannot be swapped
        dataclasses.replace(mdl, x_mean_fn=lambda Y, W: W @ Y)
    with pytest.raises(ValueError, match="compiles the leader model"):
        estimators.make_filter("srukf", model=other, kernel="numba")
    assert estimators.make_filter("srukf", model=other)._compiled is None  # auto: numpy
    assert estimators.make_filter("srukf", model=mdl)._compiled is mdl.noise
    assert isinstance(pickle.loads(pickle.dumps(mdl)), LeaderModel)


def test_compiled_path_rejects_nan_like_numpy():
    f = estimators.make_filter("srukf", kernel="numba")
    b = f.initial_belief(np.zeros((3, 5)), np.eye(5))
    z = np.ones((3, 3))
    z[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"z\[1\] contains NaN: \[nan, 1.0, 1.0\] \(a measured"):
        f.update(f.predict(b), z, np.zeros(3))
    mask = np.array([True, False, True])  # an unseen row may hold NaN
    assert np.isfinite(f.update(f.predict(b), z, np.zeros(3), mask=mask).mean).all()


def test_tria_and_cholupdate_are_the_factors_lapack_gives():
    rng = np.random.default_rng(5)
    for k in (5, 8, 14):
        A = rng.standard_normal((5, k))
        S = np.empty((5, 5))
        tria_into(A.copy(), S)
        np.testing.assert_array_equal(S, tria(A))  # the gufunc is the scalar core
        np.testing.assert_allclose(S, np.linalg.cholesky(A @ A.T), rtol=0, atol=1e-12)
        x = rng.standard_normal(5)
        for w in (0.3, -0.01):
            S1 = S.copy()
            assert cholupdate_into(S1, x.copy(), w)
            np.testing.assert_array_equal(S1, cholupdate(S, x, w))
            ref = np.linalg.cholesky(S @ S.T + w * np.outer(x, x))
            np.testing.assert_allclose(S1, ref, rtol=0, atol=1e-12)
    assert not cholupdate_into(np.eye(2), np.array([2.0, 0.0]), -1.0)  # indefinite
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        cholupdate(np.eye(2), np.array([2.0, 0.0]), -1.0)
    batch = rng.standard_normal((3, 4, 5, 7))  # leading axes broadcast
    assert tria(batch).shape == (3, 4, 5, 5)


def test_cholesky_ok_agrees_with_lapack_and_is_scale_free():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((400, 5, 5))
    P = A @ A.swapaxes(-1, -2) + 1e-3 * np.eye(5)
    P[::5] -= 4.0 * np.eye(5)  # some indefinite
    ok = cholesky_ok(P)
    lapack = np.array([np.linalg.eigvalsh(p).min() > 0 for p in P])
    assert ok.sum() > 200 and np.array_equal(ok, lapack)
    for p in P[ok]:
        np.linalg.cholesky(p)  # True means LAPACK factors it too
    sharp = np.diag([0.09, 0.04, 1e-18, 1e-18, 1e-18])[None]  # well-determined, tiny
    near = np.array([[[1.0, 1.0 - 1e-17], [1.0 - 1e-17, 1.0]]])  # singular to rounding
    assert cholesky_ok(sharp).all() and not cholesky_ok(near).any()
    assert not cholesky_ok(np.full((1, 3, 3), np.nan)).any()
