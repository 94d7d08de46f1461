"""The ``table3_2`` leader profile: one of Table 3.2's three profiles per episode, by seed."""

from __future__ import annotations

import numpy as np

import formation_env
from formation_env.profiles import TABLE3_2_PROFILES, profile_command

DT = 0.1


def _leader_commands(seed: int, steps: int = 120) -> np.ndarray:
    env = formation_env.vector_env(1, leader="table3_2", n_followers=1, formation="line",
                                   motion_noise=False)
    env.reset(seed=seed)
    out = []
    for _ in range(steps):
        env.step(np.zeros((1, 1, 2)))
        out.append(env.sim.driver(np.zeros((1, 5)), np.array([env.sim.step_count[0] * DT])))
    return np.array([[v[0], w[0]] for v, w in out])


def _which(cmds: np.ndarray) -> str:
    t = (np.arange(1, len(cmds) + 1)) * DT
    for name in TABLE3_2_PROFILES:
        v, w = profile_command(name, t)
        if np.allclose(cmds, np.stack([v, w], -1)):
            return name
    raise AssertionError("the commands are none of Table 3.2's profiles")


def test_each_episode_drives_one_of_the_three_profiles_fixed_by_its_seed():
    names = [_which(_leader_commands(s)) for s in range(12)]
    assert set(names) == set(TABLE3_2_PROFILES)  # all three occur over 12 seeds
    assert [_which(_leader_commands(s)) for s in range(4)] == names[:4]  # seeded


def test_vector_world_b_drives_the_profile_of_seed_base_plus_b():
    venv = formation_env.vector_env(6, leader="table3_2", n_followers=1, formation="line")
    venv.reset(seed=20)
    single = []
    for s in range(20, 26):
        env = formation_env.vector_env(1, leader="table3_2", n_followers=1, formation="line")
        env.reset(seed=s)
        single.append(int(env.sim.driver.choice[0]))
    assert venv.sim.driver.choice.tolist() == single
