"""PettingZoo's and Gymnasium's own API tests, on several configs."""

import pickle

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test, state_test
from pettingzoo.test.seed_test import parallel_seed_test, seed_test

import formation_env
from formation_env import formation_v1
from formation_env.single import SingleAgentEnv

CONFIGS = [
    {},
    {"scenario": "office", "formation": "wedge", "n_followers": 3},
    {"scenario": "obstacles", "leader": "random", "leader_info": "communicated"},
    {"scenario": "corridor", "formation": "column", "n_followers": 4, "leader": "agent"},
    {"formation": [(1.5, np.pi), (2.0, np.pi / 2)], "motion_noise": False, "sensor_noise": False},
    {"formation": "diamond", "n_followers": 6, "leader_ids": [0, 0, 0, 3, 3, 3], "leader": "mix"},
]
IDS = ["default", "office", "obstacles-comm", "corridor-agent", "custom-noiseless", "hierarchy"]


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_parallel_api(cfg):
    parallel_api_test(formation_env.parallel_env(**cfg), num_cycles=200)


@pytest.mark.parametrize("cfg", CONFIGS, ids=IDS)
def test_aec_api(cfg):
    # the AEC test is the one that checks observations against their space and dtype
    api_test(formation_env.env(**cfg), num_cycles=60)


@pytest.mark.parametrize("cfg", CONFIGS[:3], ids=IDS[:3])
def test_seed(cfg):
    parallel_seed_test(lambda: formation_env.parallel_env(**cfg))
    seed_test(lambda: formation_env.env(**cfg))


def test_max_cycles():
    max_cycles_test(formation_v1)


@pytest.mark.parametrize("cfg", CONFIGS[:2], ids=IDS[:2])
def test_state(cfg):
    state_test(formation_env.env(**cfg), formation_env.parallel_env(**cfg))


def test_render_headless_frames_are_not_black():
    render_test(lambda render_mode=None: formation_env.env(render_mode=render_mode))
    env = formation_env.parallel_env(scenario="office", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3
    assert frame.std() > 10  # walls, robots and background: not a uniform frame
    env.close()


def test_gymnasium_check_env_on_one_robot_view():
    check_env(SingleAgentEnv(n_followers=1), skip_render_check=True)


def test_metadata_and_names():
    env = formation_env.parallel_env(leader="agent", n_followers=3)
    assert env.metadata["name"] == "formation_v1"
    assert set(env.metadata) >= {"name", "render_modes", "render_fps", "is_parallelizable"}
    assert env.possible_agents == ["leader_0", "follower_0", "follower_1", "follower_2"]
    assert env.observation_space("follower_0") is env.observation_space("leader_0")
    assert env.state_space.shape == (20,)
    layout = env.obs_layout
    assert list(layout) == [
        "sonar",
        "leader_measurement",
        "leader_visible",
        "pose",
        "velocity",
        "slot",
        "goal",
    ]
    assert layout["sonar"].stop - layout["sonar"].start == 16
    comm = formation_env.parallel_env(leader_info="communicated").obs_layout
    assert comm["leader_state"].stop - comm["leader_state"].start == 7


def test_steps_return_fresh_buffers():
    env = formation_env.parallel_env()
    obs0, info0 = env.reset(seed=0)
    keep = {a: o.copy() for a, o in obs0.items()}
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    for o in obs0.values():
        o[:] = -123.0  # SuperSuit and RLlib write into what they get
    info0["follower_0"]["pose"][:] = -1
    obs1, _, _, _, info1 = env.step(acts)
    for a in env.agents:
        assert not np.any(obs1[a] == -123.0)
        assert obs1[a] is not obs0[a]
    assert info1["follower_0"] is not info0["follower_0"]
    assert not np.shares_memory(obs1["follower_0"], obs1["follower_1"])
    obs2, *_ = env.step(acts)
    assert not np.shares_memory(obs1["follower_0"], obs2["follower_0"])
    assert not np.allclose(keep["follower_0"], -123.0)


def test_pickling_round_trip_continues_identically():
    env = formation_env.parallel_env(scenario="office", formation="wedge", n_followers=3)
    env.reset(seed=5)
    acts = {a: np.array([0.5, 0.1], np.float32) for a in env.agents}
    for _ in range(10):
        env.step(acts)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        o1, r1, *_ = env.step(acts)
        o2, r2, *_ = clone.step(acts)
        for a in env.agents:
            np.testing.assert_array_equal(o1[a], o2[a])
            assert r1[a] == r2[a]
