"""SuperSuit paths: frame skipping (the env's ``np_random``), the adapter's infos, copies."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

ss = pytest.importorskip("supersuit")
pytest.importorskip("stable_baselines3")

import formation_env  # noqa: E402
from formation_env.integrations.supersuit import SuperSuitVecEnv  # noqa: E402

KW = {"formation": "table3_1", "n_followers": 2, "leader": "vc_wc", "max_cycles": 30}


def _zeros(env):
    return {a: np.zeros(2, np.float32) for a in env.agents}


# ------------------------------------------------------------------ np_random, frame_skip
def test_np_random_is_seeded_by_reset_and_continues_unseeded():
    env = formation_env.parallel_env(**KW)
    env.reset(seed=5)
    assert env.np_random_seed == 5
    first = env.np_random.integers(2**32, size=4)
    env.reset()  # unseeded: the same generator runs on
    second = env.np_random.integers(2**32, size=4)
    ref = np.random.Generator(np.random.PCG64(5))  # Gymnasium's seeding.np_random(5)
    np.testing.assert_array_equal(first, ref.integers(2**32, size=4))
    np.testing.assert_array_equal(second, ref.integers(2**32, size=4))
    clone = pickle.loads(pickle.dumps(env))  # a copy draws what the original draws
    np.testing.assert_array_equal(clone.np_random.integers(9, size=8), env.np_random.integers(9, size=8))


def test_frame_skip_repeats_each_action_and_sums_the_rewards():
    skipped = ss.frame_skip_v0(formation_env.parallel_env(**KW), 3)
    plain = formation_env.parallel_env(**KW)
    skipped.reset(seed=0)
    plain.reset(seed=0)
    rng = np.random.default_rng(0)
    outer = 0
    while skipped.agents:
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in skipped.agents}
        obs, rew, term, trunc, _ = skipped.step(act)
        total = dict.fromkeys(plain.agents, 0.0)
        for _ in range(3):
            o, r, *_ = plain.step(act)
            total = {a: total[a] + r[a] for a in total}
        for a in total:
            np.testing.assert_array_equal(obs[a], o[a])
            assert rew[a] == pytest.approx(total[a], rel=1e-12)
        outer += 1
    assert outer == KW["max_cycles"] // 3 and all(trunc.values())


def test_random_frame_skip_is_reproducible_from_the_reset_seed():
    def lengths(seed: int) -> list[int]:
        env = ss.frame_skip_v0(formation_env.parallel_env(**KW), (1, 4))
        env.reset(seed=seed)
        out, steps = [], 0
        while env.agents:
            env.step(_zeros(env))
            now = int(env.unwrapped.sim.step_count[0])
            out.append(now - steps)
            steps = now
        return out

    a, b, c = lengths(1), lengths(1), lengths(2)
    assert a == b and a != c
    assert set(a) - {min(a)} and max(a) <= 4  # skips vary between 1 and 4


# ------------------------------------------------------------------ the adapter's infos
def _plain_recipe(par, copies: int) -> SuperSuitVecEnv:
    concat = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(par), copies, num_cpus=0, base_class="stable_baselines3"
    )
    return SuperSuitVecEnv(concat, par)


def test_an_ended_sub_env_keeps_its_last_step_infos():
    venv = _plain_recipe(formation_env.parallel_env(**KW), 2)
    direct = formation_env.parallel_env(**KW)  # copy 0, stepped by hand
    venv.seed(7)
    venv.reset()
    direct.reset(seed=7)
    act = np.tile([0.6, 0.2], (venv.num_envs, 1)).astype(np.float32)
    for _ in range(KW["max_cycles"]):
        _, _, dones, infos = venv.step(act)
        _, _, _, _, last = direct.step({a: act[0] for a in direct.agents})
    assert dones.all()
    _, first = direct.reset()  # the next episode, from copy 0's own seed stream
    for i, agent in enumerate(direct.possible_agents):
        for key in ("pose", "formation_error", "leader_state", "velocity"):
            np.testing.assert_array_equal(infos[i][key], last[agent][key])
            np.testing.assert_array_equal(venv.reset_infos[i][key], first[agent][key])
        assert not np.array_equal(infos[i]["pose"], venv.reset_infos[i]["pose"])
        assert infos[i]["TimeLimit.truncated"] is True and "terminal_observation" in infos[i]


def test_the_adapter_refuses_to_step_before_reset():
    venv = _plain_recipe(formation_env.parallel_env(**KW), 2)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step"):
        venv.step(np.zeros((venv.num_envs, 2), np.float32))


# ------------------------------------------------------------------ copies
def _episodes(venv: SuperSuitVecEnv, n: int) -> list[np.ndarray]:
    """The first observation of each of ``n`` episodes, per copy: (copies, A, D) each."""
    shape = (venv.copies, venv.A, -1)
    out = [venv.reset().reshape(shape)]
    act = np.zeros((venv.num_envs, 2), np.float32)
    while len(out) < n:
        obs, _, dones, _ = venv.step(act)
        if dones.any():
            assert dones.all()
            out.append(obs.reshape(shape))
    return out


def test_copies_of_an_env_reset_before_cloning_play_different_episodes():
    par = formation_env.parallel_env(**KW)
    par.reset(seed=0)  # the plain recipe clones this state (and its seed stream) 3 times
    plain = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(par), 3, num_cpus=0, base_class="gymnasium"
    )
    obs, _ = plain.reset()  # without the adapter: three identical copies
    np.testing.assert_array_equal(obs[0:2], obs[2:4])
    episodes = _episodes(_plain_recipe(par, 3), 3)  # first episode and two auto-resets
    starts = [ep[k] for ep in episodes for k in range(3)]
    for i in range(len(starts)):
        for j in range(i):
            assert not np.allclose(starts[i], starts[j]), (i, j)


def test_seeded_adapter_copies_replay_their_own_streams():
    par = formation_env.parallel_env(**KW)
    a, b = _plain_recipe(par, 3), _plain_recipe(formation_env.parallel_env(**KW), 3)
    a.seed(4)
    b.seed(4)
    for ea, eb in zip(_episodes(a, 2), _episodes(b, 2)):
        np.testing.assert_array_equal(ea, eb)
