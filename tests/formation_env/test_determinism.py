"""Seeds: many-step determinism, vector world b = single env seeded s + b."""

import numpy as np
import pytest

import formation_env

CFG = {"scenario": "obstacles", "leader": "random", "n_followers": 3, "max_cycles": 300}


def random_actions(rng, agents):
    return {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in agents}


def run(env, seed, steps):
    rng = np.random.default_rng(123)
    obs, _ = env.reset(seed=seed)
    trace = [np.concatenate(list(obs.values()))]
    for _ in range(steps):
        obs, rew, term, trunc, _ = env.step(random_actions(rng, env.agents))
        trace.append(np.concatenate([*obs.values(), list(rew.values())]))
        if any(term.values()) or any(trunc.values()):
            obs, _ = env.reset()
    return trace


def test_thousand_steps_bit_for_bit():
    a = run(formation_env.parallel_env(**CFG), 7, 1000)
    b = run(formation_env.parallel_env(**CFG), 7, 1000)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_different_seeds_differ():
    a = run(formation_env.parallel_env(**CFG), 1, 5)
    b = run(formation_env.parallel_env(**CFG), 2, 5)
    assert not np.array_equal(a[0], b[0])


@pytest.mark.parametrize("leader_info", ["measured", "communicated"])
def test_vector_world_equals_single_env(leader_info):
    B, seed, steps = 4, 11, 650  # crosses one auto-reset (max_cycles = 300)
    cfg = dict(
        CFG,
        leader_info=leader_info,
        comm=formation_env.CommConfig(delay=2, dropout=0.2, pos_std=0.05),
    )
    venv = formation_env.vector_env(B, **cfg)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, B, venv.num_agents, 2))
    vobs, _ = venv.reset(seed=seed)
    v_trace = [vobs]
    for k in range(steps):
        vobs, vr, vte, vtr, _ = venv.step(acts[k])
        v_trace.append(vobs)
    for b in range(B):
        env = formation_env.parallel_env(**cfg)
        obs, _ = env.reset(seed=seed + b)
        np.testing.assert_array_equal(np.stack(list(obs.values())), v_trace[0][b])
        for k in range(steps):
            obs, r, te, tr, _ = env.step({a: acts[k, b, i] for i, a in enumerate(env.agents)})
            if te["follower_0"] or tr["follower_0"]:
                obs, _ = env.reset()  # the vector env auto-resets from the world's own stream
            np.testing.assert_array_equal(np.stack(list(obs.values())), v_trace[k + 1][b])


def test_vector_autoreset_reports_final_obs():
    venv = formation_env.vector_env(3, max_cycles=5)
    venv.reset(seed=0)
    zeros = np.zeros((3, venv.num_agents, 2))
    for k in range(5):
        obs, rew, term, trunc, infos = venv.step(zeros)
    assert trunc.all() and not term.any()
    assert infos["done"].all() and infos["final_obs"].shape == obs.shape
    assert not np.array_equal(infos["final_obs"], obs)  # obs is already the new episode's
    assert np.all(infos["step"] == 5)
    obs2, *_ = venv.step(zeros)
    assert np.all(venv.sim.step_count == 1)


def test_vector_infos_describe_the_ended_episode_before_its_reset():
    venv = formation_env.vector_env(
        2, scenario="office", formation="wedge", n_followers=2, leader="agent", max_cycles=300
    )
    venv.reset(seed=0)
    full = np.tile([1.0, 0.0], (2, venv.num_agents, 1))
    for _ in range(300):  # straight down the hallway into the far wall
        *_, infos = venv.step(full)
    assert infos["done"].all()
    assert infos["robot_collisions"].shape == (2, 3) and infos["robot_collisions"].sum() > 0
    assert np.all(venv.sim.collisions == 0)  # the new episodes start clean


def test_threaded_noise_refill_keeps_worlds_independent_of_the_batch():
    B, seed, steps = 80, 5, 70  # 80 worlds: the refill is spread over threads; 2 refills
    venv = formation_env.vector_env(B, n_followers=2, max_cycles=1000)
    obs, _ = venv.reset(seed=seed)
    acts = np.random.default_rng(1).uniform(-1, 1, (steps, B, 2, 2))
    trace = [obs[[0, 77]]]
    for k in range(steps):
        obs, *_ = venv.step(acts[k])
        trace.append(obs[[0, 77]])
    for j, b in enumerate((0, 77)):
        env = formation_env.parallel_env(n_followers=2, max_cycles=1000)
        o, _ = env.reset(seed=seed + b)
        np.testing.assert_array_equal(np.stack(list(o.values())), trace[0][j])
        for k in range(steps):
            o, *_ = env.step({a: acts[k, b, i] for i, a in enumerate(env.agents)})
            np.testing.assert_array_equal(np.stack(list(o.values())), trace[k + 1][j])
