"""Feed-forward generation (Eq. 3.1–3.3), tracking errors (Eq. 3.8), achievable heading."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.feedforward import (
    achievable_heading,
    achievable_orientation_error,
    feedforward,
)
from controllers.tracking import tracking_errors
from formation_env.formations import TABLE3_1
from formation_env.geometry import slot_position
from formation_env.kinematics import unicycle_step, wrap_angle


def test_constant_leader_gives_leader_rate_and_slot_pose() -> None:
    pose = np.array([1.0, -2.0, 0.7])
    ff = feedforward(pose, [0.3, 0.05], [0.0, 0.0], TABLE3_1)
    np.testing.assert_allclose(ff.omega, 0.05, atol=1e-12)  # Eq. (3.6)
    np.testing.assert_allclose(ff.pose[:, :2], slot_position(pose, TABLE3_1), atol=1e-12)
    assert not ff.at_rest.any()
    # θ^f − θ_l is the achievable heading, −26.57° at (√8, 3π/4) and (3, π)
    h = achievable_heading(0.3, 0.05, TABLE3_1)
    np.testing.assert_allclose(wrap_angle(ff.pose[:, 2] - pose[2]), h, atol=1e-12)
    np.testing.assert_allclose(np.degrees(h[[0, 1]]), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.degrees(h[[2, 4]]), -26.565051, atol=1e-5)
    # v^f is the slot point's speed: |v_l − ω_l o_y| and ω_l o_x
    ox, oy = TABLE3_1[:, 0] * np.cos(TABLE3_1[:, 1]), TABLE3_1[:, 0] * np.sin(TABLE3_1[:, 1])
    np.testing.assert_allclose(ff.v, np.hypot(0.3 - 0.05 * oy, 0.05 * ox), atol=1e-12)


def _leader_profile(t: float) -> tuple[float, float, float, float]:
    v = 0.3 + 0.1 * np.sin(0.5 * t)
    w = 0.08 * np.sin(0.3 * t) + 0.03
    return v, w, 0.05 * np.cos(0.5 * t), 0.024 * np.cos(0.3 * t)


def test_feedforward_derivatives_match_simulated_accelerating_leader() -> None:
    """θ^f and p^f differentiated along a simulated trajectory give ω^f and v^f."""
    h, n = 1e-3, 4000
    pose = np.zeros(3)
    poses, ffs = [], []
    for k in range(n):
        v, w, a, alpha = _leader_profile(k * h)
        ffs.append(feedforward(pose, [v, w], [a, alpha], TABLE3_1))
        poses.append(pose)
        vm, wm, _, _ = _leader_profile((k + 0.5) * h)
        pose = unicycle_step(pose, vm, wm, h)
    theta = np.unwrap(np.array([f.pose[:, 2] for f in ffs]), axis=0)
    xy = np.array([f.pose[:, :2] for f in ffs])
    w_fd = (theta[2:] - theta[:-2]) / (2 * h)
    w_ff = np.array([f.omega for f in ffs])[1:-1]
    np.testing.assert_allclose(w_fd, w_ff, atol=2e-5)  # exact Eq. (3.2)
    w_leader = np.array([_leader_profile(k * h)[1] for k in range(1, n - 1)])
    # the thesis's ω^f = ω_l is off by far more when the leader accelerates
    assert np.max(np.abs(w_ff[:, 4] - w_leader)) > 1e-3
    vel_fd = (xy[2:] - xy[:-2]) / (2 * h)
    v_ff = np.array([f.v for f in ffs])[1:-1]
    th = theta[1:-1]
    np.testing.assert_allclose(vel_fd[..., 0], v_ff * np.cos(th), atol=2e-5)
    np.testing.assert_allclose(vel_fd[..., 1], v_ff * np.sin(th), atol=2e-5)


def test_backward_motion_flips_heading_and_sign() -> None:
    ff = feedforward([0.0, 0.0, 0.3], [-0.2, 0.0], [0.0, 0.0], [1.0, np.pi / 2, 0.0])
    assert ff.v < 0.0
    np.testing.assert_allclose(ff.pose[2], 0.3, atol=1e-12)  # heading kept, k = 1


def test_leader_at_rest_falls_back_to_slot_posture() -> None:
    ff = feedforward([1.0, 2.0, 0.5], [0.0, 0.0], [0.0, 0.0], [1.0, np.pi, 0.2])
    assert ff.at_rest
    assert ff.v == 0.0 and ff.omega == 0.0
    np.testing.assert_allclose(ff.pose[2], 0.5 - 0.2)  # θ_ls = θ^d


def test_rest_speed_must_be_positive() -> None:
    with pytest.raises(ValueError, match="rest_speed must be > 0"):
        feedforward(np.zeros(3), [0.3, 0.0], [0.0, 0.0], TABLE3_1[0], rest_speed=0.0)


def test_achievable_orientation_error_vanishes_on_slot() -> None:
    leader = np.array([0.0, 0.0, 0.4])
    ff = feedforward(leader, [0.3, 0.05], [0.0, 0.0], TABLE3_1)
    err = achievable_orientation_error(leader, ff.pose, [0.3, 0.05], TABLE3_1)
    np.testing.assert_allclose(err, 0.0, atol=1e-12)


def test_tracking_errors_in_follower_frame() -> None:
    desired = np.array([[1.0, 1.0, np.pi - 0.1], [0.0, 0.0, 0.0]])
    follower = np.array([[0.0, 0.0, np.pi / 2], [0.0, 0.0, 0.0]])
    e = tracking_errors(desired, follower)
    np.testing.assert_allclose(e[0, :2], [1.0, -1.0], atol=1e-12)  # Eq. (3.8)
    np.testing.assert_allclose(e[0, 2], np.pi / 2 - 0.1, atol=1e-12)
    np.testing.assert_allclose(e[1], 0.0)
    # e3 wraps across ±π
    e = tracking_errors([0.0, 0.0, np.pi - 0.05], [0.0, 0.0, -np.pi + 0.05])
    np.testing.assert_allclose(e[2], -0.1, atol=1e-12)
