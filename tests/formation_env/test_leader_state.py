"""The leader state's one order and the measurement → leader-pose inversion."""

from __future__ import annotations

import numpy as np

import formation_env
from estimators.models import measurement_model
from formation_env.leader_state import (
    ACCELERATION,
    N_ESTIMATED,
    OMEGA,
    POSE,
    THETA,
    VELOCITY,
    V,
    X,
    leader_pose_from_measurement,
)


def test_inversion_undoes_the_measurement_model_across_pi() -> None:
    rng = np.random.default_rng(0)
    leader = np.column_stack(
        [rng.uniform(-5, 5, (50, 2)), rng.uniform(-np.pi, np.pi, 50), rng.uniform(0, 0.5, (50, 2))]
    )
    follower = np.column_stack([rng.uniform(-5, 5, (50, 2)), rng.uniform(-np.pi, np.pi, 50)])
    back = leader_pose_from_measurement(measurement_model(leader, follower), follower)
    np.testing.assert_allclose(back[:, :2], leader[:, POSE][:, :2], atol=1e-12)
    dth = np.angle(np.exp(1j * (back[:, 2] - leader[:, THETA])))
    np.testing.assert_allclose(dth, 0.0, atol=1e-12)
    assert np.all((back[:, 2] > -np.pi) & (back[:, 2] <= np.pi))
    assert leader_pose_from_measurement(np.zeros((2, 4, 3)), np.zeros(3)).shape == (2, 4, 3)


def test_the_env_publishes_the_leader_state_in_this_order() -> None:
    env = formation_env.parallel_env(leader_info="communicated", leader="vc_wc",
                                     motion_noise=False, sensor_noise=False)
    obs, infos = env.reset(seed=0)
    for _ in range(40):  # past the acceleration-limited start
        obs, _, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    st = obs["follower_0"][env.obs_layout["leader_state"]]
    assert len(st) == ACCELERATION.stop and N_ESTIMATED == OMEGA + 1 == VELOCITY.stop
    np.testing.assert_allclose(st[VELOCITY], [0.3, 0.05], atol=1e-6)  # the profile's v, ω
    np.testing.assert_allclose(infos["follower_0"]["leader_state"][:N_ESTIMATED], st[:N_ESTIMATED],
                               atol=1e-5)
    assert X == 0 and V == 3
