"""Shared test scenario: a `vc_wc` leader (v = 0.3 m/s, ω = 0.05 rad/s, dt = 0.5 s) seen by a
follower that keeps 1.5 m behind and 1 m to the side of it (thesis Sec. 4.3–4.5, the Tables 4.1–4.4
set-up). State [x, y, θ, v, ω]."""

from __future__ import annotations

import numpy as np

import estimators
from estimators.models import LeaderNoise, leader_model
from formation_env.kinematics import unicycle_step
from formation_env.leader_state import THETA

DT = 0.5
V, W = 0.3, 0.05


def simulate_vc_wc(steps: int, batch: int, seed: int, theta0: float = 0.0):
    """Truth (batch, steps, 5), follower poses (batch, steps, 3), measurements (batch, steps, 3)."""
    rng = np.random.default_rng(seed)
    mdl = leader_model("thesis")
    pose = np.zeros((batch, 3))
    pose[:, 2] = theta0
    truth, fposes = [], []
    for _ in range(steps):
        pose = unicycle_step(pose, V, W, DT)
        th = pose[:, 2]
        off = np.stack([-1.5 * np.cos(th) + np.sin(th), -1.5 * np.sin(th) - np.cos(th)], -1)
        fposes.append(np.column_stack([pose[:, :2] + off, th - 0.1]))
        truth.append(np.column_stack([pose, np.full(batch, V), np.full(batch, W)]))
    truth_a = np.stack(truth, 1)
    fp = np.stack(fposes, 1)
    z = mdl.hx(truth_a, fp) + rng.standard_normal((*truth_a.shape[:-1], 3)) * np.diag(mdl.R_sqrt)
    return truth_a, fp, z


def initial_guess(truth0: np.ndarray, seed: int):
    """A perturbed initial mean and its covariance for states truth0 (batch, 5)."""
    rng = np.random.default_rng(seed + 1000)
    sd = np.array([0.2, 0.2, 0.1, 0.05, 0.02])
    mean = truth0 + rng.standard_normal(truth0.shape) * sd
    return mean, np.diag(sd**2)


def run(f, truth, fp, z, mask=None):
    """Filter a batch over time; return the stacked means (batch, steps, 5) and beliefs."""
    mean0, cov0 = initial_guess(truth[:, 0], 0)
    b = f.initial_belief(mean0, cov0)
    means, beliefs = [], []
    for k in range(truth.shape[1]):
        if k:
            b = f.predict(b)
        b = f.update(b, z[:, k], fp[:, k], None if mask is None else mask[:, k])
        means.append(b.mean)
        beliefs.append(b)
    return np.stack(means, 1), beliefs


def sharp_updates(name: str, sigma: float, steps: int = 3, **params):
    """Filter ``name`` (``params``) at measurement noise ``sigma`` on every entry, from two
    beliefs at [2, 1, 0.2, 0.3, 0.05], σ [0.3, 0.3, 0.2, 0.3, 0.2]: ``steps`` updates on
    one measurement with a predict between, each posterior variance of θ checked against
    the scalar Kalman posterior (θ is measured directly, Eq. 4.2). Yields
    ``(posterior, exact θ variance)`` per update."""
    sharp = LeaderNoise(range_std=sigma, bearing_std=sigma, orientation_std=sigma)
    f = estimators.make_filter(name, noise=sharp, **params)
    P0 = np.diag([0.3, 0.3, 0.2, 0.3, 0.2]) ** 2
    b = f.initial_belief(np.array([[2.0, 1.0, 0.2, 0.3, 0.05]] * 2), P0)
    for k in range(steps):
        if k:
            b = f.predict(b)
        prior_var = b.cov[..., THETA, THETA]
        b = f.update(b, np.array([2.2, 0.45, 0.25]), np.zeros(3))
        exact = prior_var * sigma**2 / (prior_var + sigma**2)  # scalar Kalman posterior of θ
        np.testing.assert_allclose(b.cov[..., THETA, THETA], exact, rtol=1e-6)
        yield b, exact
