"""On a linear-Gaussian model every Gaussian filter is the Kalman filter (to 1e-9)."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

import estimators
from estimators.models import StateSpaceModel

DT = 0.5
F = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1.0]])
LQ = np.array([[0.5 * DT**2, 0], [0, 0.5 * DT**2], [DT, 0], [0, DT]]) * 0.3  # rank 2
H = np.array([[1.0, 0, 0, 0], [0.5, 1.0, 0, 0.2]])
LR = np.array([[0.2, 0.0], [0.05, 0.1]])

LINEAR = StateSpaceModel(
    dim_x=4,
    dim_z=2,
    dim_aux=0,
    fx=lambda x, dt: np.einsum("ij,...j->...i", F, x),
    F_jac=lambda x, dt: np.broadcast_to(F, (*x.shape, 4)),
    Q_sqrt=lambda x, dt: np.broadcast_to(LQ, x.shape[:-1] + LQ.shape),
    hx=lambda x, aux: np.einsum("ij,...j->...i", H, x),
    H_jac=lambda x, aux: np.broadcast_to(H, x.shape[:-1] + H.shape),
    R_sqrt=LR,
)

FILTERS = [
    ("ekf", {}),
    ("ukf", {}),
    ("ukf", {"alpha": 0.3, "beta": 2.0, "kappa": 1.0}),
    ("cdkf", {}),
    ("srukf", {}),
    ("srukf", {"alpha": 0.5}),  # negative W_0^c: exercises the Cholesky downdate
    ("srcdkf", {}),
    ("ckf", {}),
]


def _data(steps=40, batch=3, seed=0):
    rng = np.random.default_rng(seed)
    x = np.tile([0.0, 1.0, 0.5, -0.2], (batch, 1))
    zs = []
    for _ in range(steps):
        x = x @ F.T + rng.standard_normal((batch, 2)) @ LQ.T
        zs.append(x @ H.T + rng.standard_normal((batch, 2)) @ LR.T)
    return np.stack(zs, 1)


@pytest.mark.parametrize(("name", "params"), FILTERS, ids=lambda p: str(p))
def test_filter_equals_kalman_filter(name, params):
    zs = _data()
    batch, steps = zs.shape[:2]
    mean0 = np.array([[0.1, 0.9, 0.4, 0.0]] * batch) + np.arange(batch)[:, None] * 0.1
    P0 = np.diag([0.5, 0.5, 0.3, 0.3]) ** 2
    f = estimators.make_filter(name, dt=DT, model=LINEAR, **params)
    b = f.initial_belief(mean0, P0)
    kfs = []
    for i in range(batch):
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.x, kf.P, kf.F, kf.Q, kf.H, kf.R = mean0[i].copy(), P0.copy(), F, LQ @ LQ.T, H, LR @ LR.T
        kfs.append(kf)
    for k in range(steps):
        b = f.predict(b)
        skip = k % 7 == 3  # a missing measurement is a predict-only step
        b = f.update(b, None if skip else zs[:, k], None)
        for i, kf in enumerate(kfs):
            kf.predict()
            if not skip:
                kf.update(zs[i, k])
        np.testing.assert_allclose(b.mean, np.stack([kf.x for kf in kfs]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.cov, np.stack([kf.P for kf in kfs]), rtol=0, atol=1e-9)
    if b.chol is not None:  # square-root forms carry a valid lower factor
        np.testing.assert_allclose(b.chol @ b.chol.swapaxes(-1, -2), b.cov, atol=1e-12)
        assert np.allclose(np.triu(b.chol, 1), 0.0)
