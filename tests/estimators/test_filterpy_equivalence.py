"""Our batched EKF, UKF, CKF and IMM equal filterpy's on the same data (to 1e-9)."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import CubatureKalmanFilter, IMMEstimator, MerweScaledSigmaPoints
from filterpy.kalman import UnscentedKalmanFilter as FPUKF
from filterpy.kalman.CubatureKalmanFilter import spherical_radial_sigmas
from leader_scenario import initial_guess, simulate_vc_wc

import estimators
from estimators.models import leader_model
from estimators.sigma_points import weighted_mean
from formation_env.leader_state import THETA


@pytest.fixture(scope="module")
def data():
    # θ starts at 0.3 and turns 2 rad in 80 s: far from ±π, where filterpy's plain
    # state sums (CKF, IMM mixing) equal our circular means.
    truth, fp, z = simulate_vc_wc(steps=80, batch=3, seed=11, theta0=0.3)
    return truth, fp, z


@pytest.mark.parametrize(
    ("name", "params"),
    [("ekf", {}), ("ukf", {}), ("ukf", {"alpha": 0.3, "kappa": 1.0})],
    ids=["ekf", "ukf", "ukf-small-alpha"],
)
def test_batched_equals_filterpy_backend(data, name, params):
    truth, fp, z = data
    ours = estimators.make_filter(name, dt=0.5, **params)
    theirs = estimators.make_filter(name, dt=0.5, backend="filterpy", **params)
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    b = ours.initial_belief(mean0, cov0)
    bs = [theirs.initial_belief(mean0[i], cov0) for i in range(len(mean0))]
    for k in range(z.shape[1]):
        b = ours.update(ours.predict(b), z[:, k], fp[:, k])
        bs = [theirs.update(theirs.predict(bi), z[i, k], fp[i, k]) for i, bi in enumerate(bs)]
        np.testing.assert_allclose(b.mean, np.stack([bi.mean for bi in bs]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.cov, np.stack([bi.cov for bi in bs]), rtol=0, atol=1e-9)


def test_filterpy_ukf_directly(data):
    """Against a hand-built filterpy UKF (not our backend wrapper)."""
    truth, fp, z = data
    mdl = leader_model("tuned")
    mean0, cov0 = initial_guess(truth[:1, 0], 0)
    ukf = FPUKF(
        dim_x=5, dim_z=3, dt=0.5, hx=mdl.hx, fx=mdl.fx,
        points=MerweScaledSigmaPoints(5, alpha=1.0, beta=2.0, kappa=0.0, subtract=mdl.x_residual),
        x_mean_fn=lambda s, w: weighted_mean(s, w, (4,)),
        z_mean_fn=lambda s, w: weighted_mean(s, w, (1, 2)),
        residual_x=mdl.x_residual, residual_z=mdl.z_residual,
    )  # fmt: skip
    ukf.x, ukf.P, ukf.R = mean0[0].copy(), cov0.copy(), mdl.R
    ours = estimators.make_filter("ukf")
    b = ours.initial_belief(mean0[0], cov0)
    for k in range(z.shape[1]):
        ukf.Q = mdl.Q(ukf.x, 0.5)
        ukf.predict()
        ukf.update(z[0, k], follower_pose=fp[0, k])
        b = ours.update(ours.predict(b), z[0, k], fp[0, k])
    np.testing.assert_allclose(b.mean, ukf.x, atol=1e-9)
    np.testing.assert_allclose(b.cov, ukf.P, atol=1e-9)


def test_ckf_equals_filterpy(data):
    truth, fp, z = data
    mdl = leader_model("tuned")
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    ours = estimators.make_filter("ckf")
    b = ours.initial_belief(mean0, cov0)
    ckfs = []
    for i in range(len(mean0)):
        c = CubatureKalmanFilter(
            dim_x=5,
            dim_z=3,
            dt=0.5,
            hx=mdl.hx,
            fx=mdl.fx,
            residual_z=lambda a, b: mdl.z_residual(a.ravel(), b.ravel())[:, None],
        )  # fmt: skip  (filterpy's CKF keeps x and z as columns)
        c.x, c.P, c.R = mean0[i].copy(), cov0.copy(), mdl.R
        ckfs.append(c)
    for k in range(z.shape[1]):
        b = ours.update(ours.predict(b), z[:, k], fp[:, k])
        for i, c in enumerate(ckfs):
            c.Q = mdl.Q(c.x.ravel(), 0.5)
            c.predict()
            # filterpy's CKF reuses the propagated points; ours (like filterpy's UKF)
            # redraws them from the prior, so hand it the redrawn points.
            c.sigmas_f = spherical_radial_sigmas(c.x, c.P)
            c.update(z[i, k][:, None], hx_args=(fp[i, k],))
        np.testing.assert_allclose(b.mean, np.stack([c.x.ravel() for c in ckfs]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.cov, np.stack([c.P for c in ckfs]), rtol=0, atol=1e-9)


class _ModeUKF(FPUKF):
    """filterpy UKF whose Q follows the state (Eq. 4.1), for filterpy's IMMEstimator."""

    def __init__(self, mdl, fp, **kw):
        super().__init__(
            dim_x=5, dim_z=3, dt=0.5, hx=lambda x: mdl.hx(x, fp), fx=mdl.fx,
            points=MerweScaledSigmaPoints(5, 1.0, 2.0, 0.0, subtract=mdl.x_residual),
            x_mean_fn=lambda s, w: weighted_mean(s, w, (4,)),
            z_mean_fn=lambda s, w: weighted_mean(s, w, (1, 2)),
            residual_x=mdl.x_residual, residual_z=mdl.z_residual,
        )  # fmt: skip
        self.mdl, self.R = mdl, mdl.R

    def predict(self, u=None):
        self.Q = self.mdl.Q(self.x, 0.5)
        super().predict()


def test_imm_equals_filterpy_immestimator():
    # a fixed follower pose, as filterpy's IMMEstimator passes no measurement args
    truth, _, _ = simulate_vc_wc(steps=60, batch=1, seed=5, theta0=0.3)
    fp0 = np.array([-2.0, -1.0, 0.2])
    rng = np.random.default_rng(9)
    mdl = leader_model("tuned")
    z = mdl.hx(truth[0], fp0) + rng.standard_normal((60, 3)) * np.diag(mdl.R_sqrt)
    T = np.array([[0.9, 0.1], [0.2, 0.8]])
    ours = estimators.make_filter("imm", transition=T, mu0=[0.6, 0.4], mode_scales=((1.0, 1.0), (8.0, 8.0)))
    slow = mdl
    fast = leader_model(estimators.LeaderNoise(accel_std=0.16, alpha_std=float(np.deg2rad(16.0))))
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    fps = [_ModeUKF(slow, fp0), _ModeUKF(fast, fp0)]
    for f in fps:
        f.x, f.P = mean0[0].copy(), cov0.copy()
    imm = IMMEstimator(fps, np.array([0.6, 0.4]), T)
    b = ours.initial_belief(mean0[0], cov0)
    for k in range(60):
        imm.predict()
        imm.update(z[k])
        b = ours.update(ours.predict(b), z[k], fp0)
        np.testing.assert_allclose(b.mu, imm.mu, atol=1e-9)
        np.testing.assert_allclose(b.mean, imm.x, atol=1e-9)
        np.testing.assert_allclose(b.cov, imm.P, atol=1e-9)
    assert 0.0 < b.mu[1] < 1.0


def test_filterpy_backend_rejects_batches():
    f = estimators.make_filter("ukf", backend="filterpy")
    with pytest.raises(ValueError, match="backend='filterpy' runs one filter"):
        f.initial_belief(np.zeros((2, 5)), np.eye(5))
    with pytest.raises(ValueError, match="supports 'ekf' and 'ukf'"):
        estimators.make_filter("srukf", backend="filterpy")


def _atan2_mean(sigmas, w):
    """filterpy's documented angle mean: plain sums, θ by atan2 of weighted sin/cos."""
    m = np.einsum("k,...kn->...n", w, sigmas)
    th = sigmas[..., THETA]
    m[..., THETA] = np.arctan2(
        np.einsum("k,...k->...", w, np.sin(th)), np.einsum("k,...k->...", w, np.cos(th))
    )
    return m


def test_filterpy_style_hooks_are_used(data):
    """A custom x_mean_fn hook in the model reaches our UKF and filterpy's alike."""

    truth, fp, z = data
    mdl = leader_model("tuned").with_changes(x_mean_fn=_atan2_mean)
    ours = estimators.make_filter("ukf", model=mdl, alpha=0.5)
    theirs = estimators.make_filter("ukf", model=mdl, alpha=0.5, backend="filterpy")
    default = estimators.make_filter("ukf", alpha=0.5)
    mean0, cov0 = initial_guess(truth[:1, 0], 0)
    b, bt, bd = (
        ours.initial_belief(mean0[0], cov0),
        theirs.initial_belief(mean0[0], cov0),
        default.initial_belief(mean0[0], cov0),
    )
    for k in range(z.shape[1]):
        b = ours.update(ours.predict(b), z[0, k], fp[0, k])
        bt = theirs.update(theirs.predict(bt), z[0, k], fp[0, k])
        bd = default.update(default.predict(bd), z[0, k], fp[0, k])
    np.testing.assert_allclose(b.mean, bt.mean, atol=1e-9)
    np.testing.assert_allclose(b.cov, bt.cov, atol=1e-9)
    assert not np.array_equal(b.mean, bd.mean)  # the hook changed something
