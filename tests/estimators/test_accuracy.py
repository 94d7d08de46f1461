"""Accuracy and numerics on the simulated leader: RMS bounds, NEES, ±π, SPD P."""

from __future__ import annotations

import numpy as np
import pytest
from leader_scenario import DT, initial_guess, run, simulate_vc_wc
from scipy import stats

import estimators
from estimators.models import leader_model, noise_map
from formation_env.kinematics import unicycle_step
from formation_env.leader_state import OMEGA, THETA, V, X, Y

ALL = list(estimators.FILTERS)
# RMS bounds on vc_wc at the thesis's noise (after 20 s of convergence); the thesis's
# EKF on v^c ω^c: 9.1e-3 m/s, 5.1e-4 rad/s, d 0.033 m, θ 6.3e-3 rad (thesis Table 4.1).
# Measured here: every Gaussian filter ≈ 0.0033 m/s, 1.8e-3 rad/s, 0.049 m, 0.018 rad;
# SPPF and IMM (whose manoeuvre mode admits more noise) ≈ 0.009, 5.5e-3, 0.06–0.08, 0.035.
BOUNDS = {"v": 0.01, "w": 0.004, "pos": 0.07, "theta": 0.03}
LOOSE = {"v": 0.02, "w": 0.01, "pos": 0.11, "theta": 0.05}  # sppf, imm


def _rms(name, truth, fp, z, noise="thesis"):
    f = estimators.make_filter(name, dt=DT, noise=noise)
    means, _ = run(f, truth, fp, z)
    err = leader_model().x_residual(means, truth)[:, 40:]
    return {
        "v": np.sqrt(np.mean(err[..., V] ** 2)),
        "w": np.sqrt(np.mean(err[..., OMEGA] ** 2)),
        "pos": np.sqrt(np.mean(err[..., X] ** 2 + err[..., Y] ** 2)),
        "theta": np.sqrt(np.mean(err[..., THETA] ** 2)),
    }


@pytest.mark.parametrize("name", ALL)
def test_rms_under_bounds_on_vc_wc(vc_wc, name):
    rms = _rms(name, *vc_wc)
    for key, bound in (LOOSE if name in ("sppf", "imm") else BOUNDS).items():
        assert rms[key] < bound, f"{name}: RMS {key} {rms[key]:.4g} >= {bound}"
    # better than the raw measurement: position from (range, bearing) alone
    truth, fp, z = vc_wc
    th = fp[..., 2] + z[..., 1]
    raw = fp[..., :2] + z[..., :1] * np.stack([np.cos(th), np.sin(th)], -1)
    raw_rms = np.sqrt(np.mean(np.sum((raw - truth[..., X : Y + 1]) ** 2, -1)))
    assert rms["pos"] < 0.8 * raw_rms


@pytest.mark.parametrize("name", ["ekf", "ukf", "cdkf", "srukf", "srcdkf", "ckf"])
def test_nees_inside_chi_square_interval(name):
    """Truth drawn from the filter's own model (Eq. 4.1 with random p)."""
    B, K, n = 100, 60, 5
    rng = np.random.default_rng(123)
    mdl = leader_model("tuned")
    sd0 = np.array([0.2, 0.2, 0.1, 0.05, 0.02])
    x = np.tile([0.0, 0.0, 0.5, 0.3, 0.05], (B, 1))
    fp = np.array([-2.0, 1.0, 0.0])
    f = estimators.make_filter(name, dt=DT, noise="tuned")
    b = f.initial_belief(x + rng.standard_normal((B, n)) * sd0, np.diag(sd0**2))
    nees = []
    for k in range(K):
        if k:
            p = rng.standard_normal((B, 2)) * [
                mdl.Q_sqrt(x, DT)[0, V, 0] / DT,
                mdl.Q_sqrt(x, DT)[0, OMEGA, 1] / DT,
            ]
            x = mdl.fx(x, DT) + np.einsum("bij,bj->bi", noise_map(x, DT), p)
            b = f.predict(b)
        z = mdl.hx(x, fp) + rng.standard_normal((B, 3)) * np.diag(mdl.R_sqrt)
        b = f.update(b, z, fp)
        e = mdl.x_residual(b.mean, x)
        nees.append(np.einsum("bi,bi->b", e, np.linalg.solve(b.cov, e[..., None])[..., 0]))
    anees = np.mean(nees, axis=1)  # (K,) average over runs
    lo, hi = stats.chi2.ppf([0.025, 0.975], B * n) / B
    inside = np.mean((anees > lo) & (anees < hi))
    assert inside >= 0.85, f"{name}: only {inside:.0%} of steps inside [{lo:.2f}, {hi:.2f}]"
    assert lo < anees.mean() < hi


@pytest.mark.parametrize("name", ALL)
def test_theta_crossing_pi(name):
    # start at θ = π − 0.5 and turn 4 rad: θ crosses +π → −π
    truth, fp, z = simulate_vc_wc(steps=160, batch=4, seed=8, theta0=np.pi - 0.5)
    assert truth[..., THETA].min() < -2.5 and truth[..., THETA].max() > 2.5
    means, beliefs = run(estimators.make_filter(name, dt=DT, noise="thesis"), truth, fp, z)
    err = leader_model().x_residual(means, truth)
    assert np.all(np.abs(err[:, 20:, THETA]) < 0.15)
    assert np.all(np.abs(err[:, 20:, X : Y + 1]) < 0.5)
    assert np.all((means[..., THETA] > -np.pi) & (means[..., THETA] <= np.pi))
    assert np.all(beliefs[-1].var[..., THETA] < 0.05)


@pytest.mark.parametrize("name", ["ekf", "ukf", "cdkf", "srukf", "srcdkf", "ckf"])
def test_covariance_stays_symmetric_pd_over_1e5_filter_steps(name):
    """1000 filters × 100 steps, random leaders, 30 % of measurements missing."""
    B, K = 1000, 100
    rng = np.random.default_rng(7)
    mdl = leader_model("tuned")
    f = estimators.make_filter(name, dt=DT)
    x = np.column_stack(
        [
            rng.uniform(-3, 3, (B, 2)),
            rng.uniform(-np.pi, np.pi, B),
            rng.uniform(0.1, 0.5, B),
            rng.uniform(-0.15, 0.15, B),
        ]
    )
    fp = np.column_stack([rng.uniform(-3, 3, (B, 2)) + 4.0, rng.uniform(-np.pi, np.pi, B)])
    b = f.initial_belief(x, np.diag([0.3, 0.3, 0.2, 0.1, 0.05]) ** 2)
    for k in range(K):
        x = mdl.fx(x, DT)
        b = f.predict(b)
        z = mdl.hx(x, fp) + rng.standard_normal((B, 3)) * np.diag(mdl.R_sqrt)
        b = f.update(b, z, fp, mask=rng.random(B) > 0.3)
        assert np.array_equal(b.cov, b.cov.swapaxes(-1, -2))
        if k % 10 == 9:
            assert np.linalg.eigvalsh(b.cov).min() > 0.0
    assert np.all(np.isfinite(b.mean))


@pytest.mark.parametrize("name", ALL)
def test_missing_measurements_are_predict_only(vc_wc, name):
    truth, fp, z = vc_wc
    f = estimators.make_filter(name, dt=DT)
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    b = f.update(f.initial_belief(mean0, cov0), z[:, 0], fp[:, 0])
    prior = f.predict(b)
    assert f.update(prior, None, fp[:, 1]) is prior
    mask = np.arange(len(mean0)) % 2 == 0
    znan = np.where(mask[:, None], z[:, 1], np.nan)  # unmeasured rows may hold NaN
    post = f.update(prior, znan, fp[:, 1], mask=mask)
    np.testing.assert_array_equal(post.mean[~mask], prior.mean[~mask])
    assert not np.allclose(post.mean[mask], prior.mean[mask])
    # 20 s without the leader: uncertainty grows, then a few measurements recover it
    g = prior
    for _ in range(40):
        g = f.predict(g)
    assert np.all(g.var[..., X] > prior.var[..., X])


@pytest.mark.parametrize("name", ALL)
def test_nan_measurement_raises(name):
    f = estimators.make_filter(name)
    b = f.predict(f.initial_belief(np.array([2.0, 0.0, 0.0, 0.3, 0.0]), np.eye(5) * 0.01))
    with pytest.raises(ValueError, match="z contains NaN"):
        f.update(b, np.array([1.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="follower_pose contains NaN"):
        f.update(b, np.array([1.0, 0.0, 0.0]), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"z must have shape \(\.\.\., 3\)"):
        f.update(b, np.zeros(2), np.zeros(3))


def test_factory_rejects_bad_names():
    with pytest.raises(ValueError, match="name must be one of"):
        estimators.make_filter("kf")
    with pytest.raises(ValueError, match="noise must be a LeaderNoise or one of"):
        estimators.make_filter("ukf", noise="loud")
    with pytest.raises(TypeError):
        estimators.make_filter("ekf", alpha=0.1)
    with pytest.raises(ValueError, match="dt must be a finite float > 0"):
        estimators.make_filter("ukf", dt=0.0)


def test_sppf_is_reproducible_with_a_seed(vc_wc):
    data = tuple(a[:2, :20] for a in vc_wc)
    a, _ = run(estimators.make_filter("sppf", rng=4), *data)
    b, _ = run(estimators.make_filter("sppf", rng=4), *data)
    c, _ = run(estimators.make_filter("sppf", rng=5), *data)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def _turning_leader(B: int, K: int, seed: int):
    """A leader that holds ω = 0.05 rad/s for 60 s, then turns at ω = 0.08 sin(2πt/60)
    (``vc_wc`` then ``vc_wd``, as in ``mix``), v = 0.3 m/s; a follower 1.5 m behind and
    1 m beside it; the env's measurement noise (σ 0.1 m, 5°, 5°)."""
    rng = np.random.default_rng(seed)
    mdl = leader_model("tuned")
    pose = np.zeros((B, 3))
    pose[:, 2] = rng.uniform(-np.pi, np.pi, B)
    truth, fps = [], []
    for k in range(K):
        t = k * DT
        w = 0.05 if t < 60.0 else 0.08 * np.sin(2 * np.pi * (t - 60.0) / 60.0)
        th = pose[:, 2]
        off = np.stack([-1.5 * np.cos(th) + np.sin(th), -1.5 * np.sin(th) - np.cos(th)], -1)
        fps.append(np.column_stack([pose[:, :2] + off, th - 0.1]))
        truth.append(np.column_stack([pose, np.full(B, 0.3), np.full(B, w)]))
        pose = unicycle_step(pose, 0.3, w, DT)
    truth_a, fp = np.stack(truth, 1), np.stack(fps, 1)
    z = mdl.hx(truth_a, fp) + rng.standard_normal((*truth_a.shape[:-1], 3)) * np.diag(mdl.R_sqrt)
    return truth_a, fp, z


def test_imm_tracks_a_turn_rate_that_holds_then_changes_consistently():
    """The IMM of quiet and turning modes (estimators.factory.IMM_MODES) against the
    single model at the tuned noise, ω error against the truth: while ω holds (20-60 s)
    under 0.3 of the single model's (measured 0.0023 vs 0.018 rad/s), while it swings
    (60-120 s) no worse than it (0.0225 both); the NEES stays inside χ²₅'s 95 %
    interval on average, with ≥ 80 % of the steps inside."""
    truth, fp, z = _turning_leader(B=24, K=240, seed=3)
    mdl = leader_model("tuned")
    hold, swing, nees = {}, {}, {}
    for name in ("ukf", "imm"):
        means, beliefs = run(estimators.make_filter(name, dt=DT), truth, fp, z)
        err = mdl.x_residual(means, truth)
        hold[name] = float(np.sqrt(np.mean(err[:, 40:120, OMEGA] ** 2)))
        swing[name] = float(np.sqrt(np.mean(err[:, 120:, OMEGA] ** 2)))
        e = err[:, 40:].transpose(1, 0, 2)
        P = np.stack([b.cov for b in beliefs[40:]])
        nees[name] = np.einsum("kbi,kbi->kb", e, np.linalg.solve(P, e[..., None])[..., 0])
    assert hold["imm"] < 0.3 * hold["ukf"] and hold["imm"] < 0.006, hold
    assert swing["imm"] < 1.1 * swing["ukf"], swing
    lo, hi = stats.chi2.ppf([0.025, 0.975], 5)
    assert lo < nees["imm"].mean() < hi, nees["imm"].mean()
    assert np.mean((nees["imm"] > lo) & (nees["imm"] < hi)) >= 0.8


def test_imm_moves_to_a_turning_mode_when_the_turn_rate_changes():
    """The mode probabilities: the quiet modes (0, 1) while ω holds, the turning modes
    (2, 3) once it changes."""
    truth, fp, z = _turning_leader(B=8, K=200, seed=2)
    f = estimators.make_filter("imm")
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    b = f.initial_belief(mean0, cov0)
    mu = []
    for k in range(truth.shape[1]):
        b = f.update(f.predict(b) if k else b, z[:, k], fp[:, k])
        mu.append(b.mu)
    mu = np.array(mu)  # (K, B, M)
    assert mu.shape[-1] == len(estimators.factory.IMM_MODES)
    quiet = mu[60:120, :, :2].sum(-1).mean()  # 30-60 s: ω holds
    turning = mu[150:200, :, 2:].sum(-1).mean()  # 75-100 s: ω swings
    assert quiet > 0.6 and turning > 0.5, (quiet, turning)


def test_imm_mode_options_are_checked():
    with pytest.raises(ValueError, match=r"mode_scales must be two or more \(accel, alpha\)"):
        estimators.make_filter("imm", mode_scales=((1.0, 1.0),))
    with pytest.raises(ValueError, match="mode_scales must be finite factors > 0"):
        estimators.make_filter("imm", mode_scales=((1.0, 1.0), (0.0, 2.0)))
    for dt in (0.1, 0.5):  # the leader stays in a mode for ~IMM_SOJOURN seconds, whatever dt
        T = estimators.make_filter("imm", dt=dt).transition
        stay = np.exp(-dt / estimators.factory.IMM_SOJOURN)
        np.testing.assert_allclose(np.diag(T), stay)
        np.testing.assert_allclose(T.sum(1), 1.0)
    two = estimators.make_filter("imm", mode_scales=((1.0, 1.0), (10.0, 10.0)))
    assert len(two.filters) == 2 and np.allclose(two.transition.sum(1), 1.0)
    assert two.filters[1].model.noise.alpha_std == pytest.approx(10 * np.deg2rad(2.0))


@pytest.mark.parametrize("name", ALL)
def test_filters_and_beliefs_pickle(name):
    import pickle

    f = estimators.make_filter(name)
    b = f.initial_belief(np.array([2.0, 1.0, 0.2, 0.3, 0.05]), np.eye(5) * 0.01)
    f2, b2 = pickle.loads(pickle.dumps((f, b)))
    z, fp = np.array([2.2, 0.4, 0.2]), np.zeros(3)
    if name == "sppf":  # same generator state on both sides
        np.testing.assert_array_equal(
            f.update(f.predict(b), z, fp).mean, f2.update(f2.predict(b2), z, fp).mean
        )
    else:
        np.testing.assert_array_equal(
            f.update(f.predict(b), z, fp).cov, f2.update(f2.predict(b2), z, fp).cov
        )


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_filterpy_backend_pickles(name):
    import pickle

    f = estimators.make_filter(name, backend="filterpy")
    f2 = pickle.loads(pickle.dumps(f))
    b = f.initial_belief(np.array([2.0, 1.0, 0.2, 0.3, 0.05]), np.eye(5) * 0.01)
    z, fp = np.array([2.2, 0.4, 0.2]), np.zeros(3)
    np.testing.assert_allclose(
        f.update(f.predict(b), z, fp).mean, f2.update(f2.predict(b), z, fp).mean
    )
