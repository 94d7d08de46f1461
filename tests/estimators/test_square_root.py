"""Square-root filters equal their full forms on the nonlinear leader model; the
batched Cholesky up/downdate and tria are exact."""

from __future__ import annotations

import numpy as np
import pytest
from leader_scenario import run, sharp_updates, simulate_vc_wc

import estimators
from estimators.linalg import cholupdate, tria
from formation_env.leader_state import THETA


@pytest.mark.parametrize(
    ("sr", "full", "params"),
    [
        ("srukf", "ukf", {}),
        ("srukf", "ukf", {"alpha": 0.5}),  # W_0^c < 0: downdates in the predict too
        ("srukf", "ukf", {"alpha": 0.2, "beta": 2.0, "kappa": 1.0}),
        ("srukf", "ukf", {"posterior": "qr"}),
        ("srukf", "ukf", {"posterior": "qr", "alpha": 0.5}),
        ("srcdkf", "cdkf", {}),
        ("srcdkf", "cdkf", {"h": 2.0}),
    ],
)
def test_square_root_equals_full_form(sr, full, params):
    truth, fp, z = simulate_vc_wc(steps=120, batch=4, seed=21, theta0=2.5)  # crosses ±π
    mask = np.random.default_rng(0).random(z.shape[:2]) > 0.2
    m_sr, b_sr = run(estimators.make_filter(sr, **params), truth, fp, z, mask)
    full_params = {k: v for k, v in params.items() if k != "posterior"}
    m_full, b_full = run(estimators.make_filter(full, **full_params), truth, fp, z, mask)
    np.testing.assert_allclose(m_sr, m_full, rtol=0, atol=1e-9)
    for a, b in zip(b_sr, b_full):
        np.testing.assert_allclose(a.cov, b.cov, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.chol @ a.chol.swapaxes(-1, -2), a.cov, atol=1e-15)


SR_PATHS = [
    ("srukf", {"kernel": "numpy"}),
    ("srukf", {"kernel": "numpy", "posterior": "qr"}),
    ("srukf", {"kernel": "numpy", "alpha": 0.5}),  # W_0^c < 0: downdates in the predict
    ("srukf", {"kernel": "numba"}),
    ("srukf", {"kernel": "numba", "posterior": "qr"}),
    ("srcdkf", {}),
]


@pytest.mark.parametrize(("name", "params"), SR_PATHS, ids=str)
def test_square_root_filter_never_refactorizes(monkeypatch, name, params):
    """After initial_belief, the SR filters never call np.linalg.cholesky (the numpy
    paths; the compiled kernel has no numpy call to intercept, the next test covers it)."""
    f = estimators.make_filter(name, **params)
    b = f.initial_belief(np.array([2.0, 1.0, 0.2, 0.3, 0.05]), np.eye(5) * 0.01)

    def boom(*a, **k):
        raise AssertionError("np.linalg.cholesky called")

    monkeypatch.setattr(np.linalg, "cholesky", boom)
    for _ in range(5):
        b = f.update(f.predict(b), np.array([2.0, 0.4, 0.1]), np.zeros(3))
    assert np.isfinite(b.chol).all()


@pytest.mark.parametrize(
    ("name", "params"), [p for p in SR_PATHS if "qr" in str(p) or p[0] == "srcdkf"], ids=str
)
def test_square_root_update_keeps_a_posterior_below_rounding_of_p(name, params):
    """A measurement 1e8 times sharper than the prior: the posterior variance of θ is
    σ² = 1e-18 (θ is measured directly, Eq. 4.2), below the rounding of the prior's
    0.04. A QR of the compound matrix keeps it; P⁻ − K P_zz Kᵀ loses it to rounding
    (0 or negative), so a Cholesky of P would fail or be wrong here. (The rank-1
    downdate form fails too, by design: it raises.)"""
    for b, exact in sharp_updates(name, 1e-9, **params):
        np.testing.assert_allclose(b.chol[..., THETA, THETA] ** 2, exact, rtol=1e-6)
        assert np.all(np.diagonal(b.chol, axis1=-2, axis2=-1) > 0)
        assert np.allclose(np.triu(b.chol, 1), 0.0)


@pytest.mark.parametrize("weight", [0.7, -0.05, np.array([0.2, -0.1, 1.0])])
def test_cholupdate_batched(weight):
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, 6, 10))
    P = A @ A.swapaxes(-1, -2)
    S = np.linalg.cholesky(P)
    x = rng.standard_normal((3, 6))
    w = np.asarray(weight)[..., None, None]
    S1 = cholupdate(S, x, weight)
    np.testing.assert_allclose(
        S1 @ S1.swapaxes(-1, -2), P + w * x[..., :, None] * x[..., None, :], atol=1e-12
    )
    assert np.allclose(np.triu(S1, 1), 0.0) and np.all(np.diagonal(S1, axis1=-2, axis2=-1) > 0)


def test_cholupdate_downdate_to_indefinite_raises():
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        cholupdate(np.eye(2), np.array([2.0, 0.0]), -1.0)


def test_tria_gives_the_lower_factor():
    A = np.random.default_rng(2).standard_normal((4, 5, 8))
    S = tria(A)
    np.testing.assert_allclose(S, np.linalg.cholesky(A @ A.swapaxes(-1, -2)), atol=1e-12)
