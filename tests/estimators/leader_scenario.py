"""Shared test scenario: a `vc_wc` leader (v = 0.3 m/s, ω = 0.05 rad/s, dt = 0.5 s) seen by a
follower that keeps 1.5 m behind and 1 m to the side of it (thesis Sec. 4.3–4.5, the Tables 4.1–4.4
set-up). State [x, y, θ, v, ω]."""

from __future__ import annotations

import numpy as np

from estimators.models import leader_model
from formation_env.kinematics import unicycle_step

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
