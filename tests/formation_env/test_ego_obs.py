"""The opt-in egocentric observation fields (``ego_obs``): values, bounds, default layout."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from formation_env.geometry import slot_position

OLD_FIELDS = ["sonar", "leader_measurement", "leader_visible", "pose", "velocity", "slot", "goal"]


def _own_frame(point, pose):
    d = point - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


@pytest.mark.parametrize("leader_info", ["communicated", "measured"])
def test_slot_ego_is_the_true_slot_in_the_followers_frame_without_noise(leader_info):
    env = formation_env.parallel_env(
        leader_info=leader_info, ego_obs=True, sensor_noise=False, motion_noise=False
    )
    obs, infos = env.reset(seed=3)
    for _ in range(20):
        obs, _, _, _, infos = env.step({a: np.array([0.4, -0.2]) for a in env.agents})
    L = env.obs_layout
    for k, a in enumerate(env.agents):
        truth = slot_position(infos[a]["leader_state"][:3], env.config.slots[k])
        want = _own_frame(truth, infos[a]["pose"])
        np.testing.assert_allclose(obs[a][L["slot_ego"]], want, atol=1e-5)
        if leader_info == "communicated":
            lead = infos[a]["leader_state"]
            ego = obs[a][L["leader_ego"]]
            np.testing.assert_allclose(ego[:2], _own_frame(lead[:2], infos[a]["pose"]), atol=1e-5)
            np.testing.assert_allclose(ego[3:], lead[3:5], atol=1e-6)


def test_default_layout_is_unchanged_and_ego_fields_come_last():
    for info in ("measured", "communicated"):
        plain = formation_env.parallel_env(leader_info=info)
        ego = formation_env.parallel_env(leader_info=info, ego_obs=True)
        assert "slot_ego" not in plain.obs_layout and "leader_ego" not in plain.obs_layout
        extra = [k for k in ego.obs_layout if k not in plain.obs_layout]
        assert extra == (["slot_ego", "leader_ego"] if info == "communicated" else ["slot_ego"])
        for k, sl in plain.obs_layout.items():  # old fields keep their place
            assert ego.obs_layout[k] == sl
        assert list(plain.obs_layout)[: len(OLD_FIELDS)] == OLD_FIELDS
        D = plain.observation_space("follower_0").shape[0]
        assert ego.obs_layout[extra[0]].start == D


def test_slot_ego_is_zero_while_a_measured_leader_is_unseen_and_stays_in_the_space():
    env = formation_env.vector_env(4, scenario="office", leader="route", leader_info="measured",
                                   ego_obs=True, formation="wedge", n_followers=3)
    obs, _ = env.reset(seed=0)
    L, space = env.obs_layout, env.single_observation_space
    unseen = 0
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs, *_ = env.step(rng.uniform(-1, 1, (4, env.num_agents, 2)))
        hidden = obs[..., L["leader_visible"]][..., 0] < 0.5
        assert np.all(obs[hidden][:, L["slot_ego"]] == 0.0)
        unseen += int(hidden.sum())
        assert np.all(obs >= space.low) and np.all(obs <= space.high)
    assert unseen > 0  # random followers lose the leader behind the office's walls


def test_vector_env_world_equals_the_single_env_with_ego_fields():
    kw = {"leader_info": "communicated", "ego_obs": True, "n_followers": 2, "formation": "line"}
    venv = formation_env.vector_env(2, **kw)
    vobs, _ = venv.reset(seed=5)
    env = formation_env.parallel_env(**kw)
    obs, _ = env.reset(seed=6)
    np.testing.assert_array_equal(vobs[1], np.stack([obs[a] for a in env.agents]))
