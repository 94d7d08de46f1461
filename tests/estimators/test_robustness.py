"""The filters on inputs at the edge of their model: bad initial covariances, long
steps, absurd measurements, NaN, and the filterpy backend's checks."""

from __future__ import annotations

import numpy as np
import pytest
from leader_scenario import sharp_updates

import estimators
from estimators.models import leader_model
from formation_env.kinematics import unicycle_step
from formation_env.leader_state import THETA, X, Y

ALL = list(estimators.FILTERS)
M0 = np.array([2.0, 1.0, 0.2, 0.3, 0.05])
P0 = np.diag([0.3, 0.3, 0.2, 0.3, 0.2]) ** 2


def _filters():
    """Every filter and the filterpy backend's two."""
    out = [(name, estimators.make_filter(name)) for name in ALL]
    for name in ("ekf", "ukf"):
        out.append((f"filterpy-{name}", estimators.make_filter(name, backend="filterpy")))
    return out


def _assert_pd(cov):
    np.testing.assert_allclose(cov, np.swapaxes(cov, -1, -2), rtol=1e-12, atol=0)
    assert np.linalg.eigvalsh(cov).min() > 0.0
    np.linalg.cholesky(cov)


@pytest.mark.parametrize(("name", "f"), _filters(), ids=lambda x: x if isinstance(x, str) else "")
def test_initial_covariance_must_be_symmetric_positive_definite(name, f):
    bad = P0.copy()
    bad[0, 1] = 0.05  # lower triangle alone would pass a Cholesky
    with pytest.raises(ValueError, match=r"cov must be symmetric, got max \|P - Pᵀ\| = 0.05"):
        f.initial_belief(M0, bad)
    with pytest.raises(ValueError, match="cov must be symmetric positive definite, its smallest eigenvalue is -1"):
        f.initial_belief(M0, -np.eye(5))
    with pytest.raises(ValueError, match=r"cov contains NaN"):
        f.initial_belief(M0, np.full((5, 5), np.nan))
    rounding = P0.copy()
    rounding[0, 1] = 1e-18  # within rounding of max |P| = 0.09: symmetrized, not refused
    b = f.initial_belief(M0, rounding)
    cov = b.cov if not hasattr(b, "particles") else b.covs[0]
    np.testing.assert_array_equal(cov, cov.T)
    assert cov[0, 1] == cov[1, 0] == 5e-19


def test_batched_initial_covariance_names_the_element():
    f = estimators.make_filter("ukf")
    covs = np.stack([P0, P0, P0])
    covs[2, 3, 4] += 0.01
    with pytest.raises(ValueError, match=r"cov\[2\] must be symmetric"):
        f.initial_belief(np.tile(M0, (3, 1)), covs)


@pytest.mark.parametrize("dt", [0, -1, float("nan"), float("inf"), True])
@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_filterpy_backend_validates_dt_like_numpy(name, dt):
    for backend in ("numpy", "filterpy"):
        with pytest.raises(ValueError, match=r"dt must be a finite float > 0 \[s\], got"):
            estimators.make_filter(name, dt=dt, backend=backend)


def _leader_run(dt, steps=80, batch=32, seed=0):
    """A leader with slowly varying (v, ω) sampled every ``dt`` s, a follower beside it."""
    rng = np.random.default_rng(seed)
    mdl = leader_model("tuned")
    pose = np.zeros((batch, 3))
    pose[:, 2] = rng.uniform(-3.0, 3.0, batch)
    truth, fps = [], []
    for k in range(steps):
        v = 0.3 + 0.1 * np.sin(0.01 * k * dt + np.arange(batch))
        w = np.full(batch, 0.05 * np.cos(0.02 * k * dt))
        pose = unicycle_step(pose, v, w, dt)
        th = pose[:, 2]
        off = np.stack([-1.5 * np.cos(th) + np.sin(th), -1.5 * np.sin(th) - np.cos(th)], -1)
        fps.append(np.column_stack([pose[:, :2] + off, th - 0.1]))
        truth.append(np.column_stack([pose, v, w]))
    truth_a, fp = np.stack(truth, 1), np.stack(fps, 1)
    z = mdl.hx(truth_a, fp) + rng.standard_normal((*truth_a.shape[:-1], 3)) * np.diag(mdl.R_sqrt)
    return truth_a, fp, z


@pytest.mark.parametrize(("name", "dt"), [("ukf", 10.0), ("ckf", 10.0), ("imm", 5.0), ("imm", 10.0),
                                          ("cdkf", 10.0), ("ekf", 10.0), ("sppf", 10.0)])  # fmt: skip
def test_long_steps_keep_every_covariance_positive_definite(name, dt):
    """At dt = 5-10 s the sigma points' heading residuals wrap across ±π and
    P⁻ − K P_zz Kᵀ turns indefinite (eigenvalues down to −17 before the repair);
    every returned belief is PD, and the UKF/CKF's sigma-point Joseph fallback keeps
    the NEES within reason where a bare eigenvalue floor reached 1e13."""
    truth, fp, z = _leader_run(dt)
    f = estimators.make_filter(name, dt=dt, **({"n_particles": 10} if name == "sppf" else {}))
    b = f.initial_belief(truth[:, 0] + np.array([0.2, 0.2, 0.1, 0.05, 0.02]), P0)
    mask = np.random.default_rng(1).random(z.shape[:2]) > 0.1
    worst = 0.0
    for k in range(1, z.shape[1]):
        b = f.predict(b)
        _assert_pd(b.cov)
        b = f.update(b, z[:, k], fp[:, k], mask[:, k])
        _assert_pd(b.cov)
        assert np.isfinite(b.mean).all()
        e = b.mean - truth[:, k]
        e[:, THETA] = (e[:, THETA] + np.pi) % (2 * np.pi) - np.pi
        worst = max(worst, float(np.einsum("bi,bi->b", e, np.linalg.solve(b.cov, e[..., None])[..., 0]).max()))
    if name in ("ukf", "ckf"):
        assert worst < 1e6


def test_random_measurements_at_dt_10_stay_definite():
    """Measurements that fit no trajectory at all (the harshest case for the update)."""
    rng = np.random.default_rng(0)
    for name in ("ukf", "ckf", "cdkf", "ekf"):
        f = estimators.make_filter(name, dt=10.0)
        mean = np.tile(M0, (64, 1))
        mean[:, X : Y + 1] += rng.normal(size=(64, 2))
        b = f.initial_belief(mean, P0)
        for _ in range(100):
            z = np.column_stack([rng.uniform(1, 5, 64), rng.uniform(-3, 3, 64), rng.uniform(-3, 3, 64)])
            b = f.update(f.predict(b), z, np.zeros(3))
            _assert_pd(b.cov)


@pytest.mark.parametrize(("name", "f"), _filters(), ids=lambda x: x if isinstance(x, str) else "")
@pytest.mark.parametrize("scale", [1e155, 1e200, 1e300])
def test_absurd_range_raises_a_clear_error(name, f, scale):
    b = f.predict(f.initial_belief(M0, P0))
    with pytest.raises(ValueError, match=r"z = \[1e\+\d+, 0.1, 0.1\] is too far from the prediction"):
        f.update(b, np.array([scale, 0.1, 0.1]), np.zeros(3))
    if not name.startswith("filterpy"):  # batched: the element is named, the rest is fine
        bb = f.predict(f.initial_belief(np.tile(M0, (3, 1)), P0))
        z = np.tile([2.0, 0.1, 0.1], (3, 1))
        z[1, 0] = scale
        with pytest.raises(ValueError, match=r"z\[1\] = \[1e\+\d+, 0.1, 0.1\] is too far"):
            f.update(bb, z, np.zeros(3))
        post = f.update(bb, z, np.zeros(3), mask=np.array([True, False, True]))
        assert np.isfinite(post.mean).all() and np.isfinite(post.cov).all()


def test_large_but_representable_range_gives_a_finite_belief():
    for name in ALL:
        f = estimators.make_filter(name)
        b = f.update(f.predict(f.initial_belief(M0, P0)), np.array([1e6, 0.1, 0.1]), np.zeros(3))
        assert np.isfinite(b.mean).all() and np.isfinite(b.cov).all(), name


@pytest.mark.parametrize(("name", "f"), _filters(), ids=lambda x: x if isinstance(x, str) else "")
def test_nan_messages_name_the_argument_and_the_row(name, f):
    if name.startswith("filterpy"):
        b = f.predict(f.initial_belief(M0, P0))
        with pytest.raises(ValueError, match=r"^z contains NaN: \[1.0, nan, 0.0\] \(a measured element: pass mask=False"):
            f.update(b, np.array([1.0, np.nan, 0.0]), np.zeros(3))
        with pytest.raises(ValueError, match=r"^follower_pose contains inf: \[0.0, inf, 0.0\]$"):
            f.update(b, np.array([1.0, 0.0, 0.0]), np.array([0.0, np.inf, 0.0]))
        return
    b = f.predict(f.initial_belief(np.tile(M0, (4, 1)), P0))
    z = np.tile([2.0, 0.1, 0.1], (4, 1))
    z[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"^z\[2\] contains NaN: \[2.0, nan, 0.1\] \(a measured element"):
        f.update(b, z, np.zeros(3))
    fp = np.zeros((4, 3))
    fp[3, 2] = np.nan
    with pytest.raises(ValueError, match=r"^follower_pose\[3\] contains NaN: \[0.0, 0.0, nan\]$"):
        f.update(b, np.tile([2.0, 0.1, 0.1], (4, 1)), fp)


def test_sppf_raises_value_errors_not_linalg_errors():
    f = estimators.make_filter("sppf", n_particles=10)
    with pytest.raises(ValueError, match="positive definite"):
        f.initial_belief(M0, np.diag([1.0, 1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="dt must be a finite float > 0"):
        estimators.make_filter("sppf", dt=-1.0)


def test_negative_centre_weight_never_returns_an_indefinite_belief():
    """alpha = 0.25 (W^c_0 ≈ −12) at dt = 10: the predicted and updated P go indefinite
    without the repair; every belief returned is PD, until the innovation covariance
    itself turns indefinite (after 35 steps here), which raises a clear error."""
    rng = np.random.default_rng(0)
    f = estimators.make_filter("ukf", dt=10.0, alpha=0.25)
    mean = np.tile(M0, (64, 1))
    mean[:, X : Y + 1] += rng.normal(size=(64, 2))
    b = f.initial_belief(mean, P0)
    steps = 0
    with pytest.raises(ValueError, match=r"the innovation covariance of z\[\d+\] is not positive definite"):
        for _ in range(100):
            b = f.predict(b)
            _assert_pd(b.cov)
            z = np.column_stack([rng.uniform(1, 5, 64), rng.uniform(-3, 3, 64), rng.uniform(-3, 3, 64)])
            b = f.update(b, z, np.zeros(3))
            _assert_pd(b.cov)
            steps += 1
    assert steps >= 3  # repaired steps first (without the repair P is indefinite by then)


def test_ekf_joseph_form_keeps_a_posterior_below_rounding_of_p():
    """A measurement 1e8 times sharper than the prior: K H rounds to exactly I on θ,
    so (I − K H) P⁻ leaves a variance of 0 where the Joseph form
    (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ keeps the true σ² = 1e-18 (and P stays PD)."""
    for b, _ in sharp_updates("ekf", 1e-9):
        _assert_pd(b.cov)


def test_predict_with_a_negative_centre_weight_returns_a_definite_prior():
    """fx = (a², b) with W^c_0 < 0 (alpha 0.3, beta −1): Σ W^c ΔY ΔYᵀ is −σ⁴ along a,
    an indefinite P⁻; the prior returned has its eigenvalues floored instead."""
    from estimators.models import StateSpaceModel

    LQ = np.diag([1e-2, 1e-2])
    model = StateSpaceModel(
        dim_x=2, dim_z=1, dim_aux=0,
        fx=lambda x, dt: np.stack([x[..., 0] ** 2, x[..., 1]], -1),
        F_jac=lambda x, dt: np.broadcast_to(np.eye(2), (*x.shape, 2)),
        Q_sqrt=lambda x, dt: np.broadcast_to(LQ, (*x.shape, 2)),
        hx=lambda x, aux: x[..., 1:],
        H_jac=lambda x, aux: np.broadcast_to(np.array([[0.0, 1.0]]), (*x.shape[:-1], 1, 2)),
        R_sqrt=np.eye(1),
    )  # fmt: skip
    f = estimators.make_filter("ukf", model=model, alpha=0.3, beta=-1.0)
    b = f.predict(f.initial_belief(np.zeros((3, 2)), np.eye(2)))
    _assert_pd(b.cov)
    np.testing.assert_allclose(b.cov[:, 1, 1], 1.0 + 1e-4)  # the linear part is untouched
