"""Expert policies on the real env: action dicts, the vector form, infos["expert_action"]."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import formation_env
from controllers import EXPERTS, expert_policy
from formation_env.vector import FormationVectorEnv


def _env(**kw):
    kw.setdefault("motion_noise", False)
    kw.setdefault("sensor_noise", False)
    return formation_env.parallel_env(max_cycles=400, **kw)


@pytest.mark.parametrize("leader_info", ["communicated", "measured"])
@pytest.mark.parametrize("name", ["approx_linearization", "hybrid", "blended_hybrid"])
def test_expert_holds_formation_in_env(name: str, leader_info: str) -> None:
    env = _env(leader_info=leader_info)
    obs, _ = env.reset(seed=0)
    ex = expert_policy(name, env)
    errs = []
    for _ in range(300):
        act = ex(obs)
        assert set(act) == {a for a in env.possible_agents if a.startswith("follower_")}
        for a in act.values():
            assert a.shape == (2,) and a.dtype == np.float32
            assert np.all(np.abs(a) <= 1.0)
        obs, _, _, _, infos = env.step(act)
        errs.append([infos[a]["formation_error"] for a in act])
    e = np.array(errs)[200:]
    r = np.sqrt(np.mean(e**2, axis=0))
    assert np.max(r[:, 0]) < 5e-3 and np.max(r[:, 1]) < 5e-3


def test_env_fills_expert_action_through_config() -> None:
    env = _env(expert="hybrid")
    obs, infos = env.reset(seed=1)
    # the same call the env makes: expert_policy(cfg.expert, env), on a fresh policy
    ref = expert_policy("hybrid", _env())
    assert all("expert_action" in infos[a] for a in env.possible_agents if a.startswith("f"))
    np.testing.assert_allclose(
        infos["follower_0"]["expert_action"], ref(obs)["follower_0"], atol=1e-6
    )


def test_vector_form_equals_single_env() -> None:
    B = 2
    venv = FormationVectorEnv(B, motion_noise=False, sensor_noise=True, max_cycles=400)
    vobs, _ = venv.reset(seed=5)
    vex = expert_policy("blended_hybrid", venv)
    envs = [
        formation_env.parallel_env(motion_noise=False, sensor_noise=True, max_cycles=400)
        for _ in range(B)
    ]
    sobs = [e.reset(seed=5 + b)[0] for b, e in enumerate(envs)]
    sex = [expert_policy("blended_hybrid", e) for e in envs]
    for _ in range(20):
        vact = vex.act_batch(vobs)
        assert vact.shape == (B, venv.num_agents, 2)
        for b in range(B):
            sact = sex[b](sobs[b])
            for a, act in sact.items():
                np.testing.assert_allclose(vact[b, venv.agents.index(a)], act, atol=1e-5)
            sobs[b] = envs[b].step(sact)[0]
        vobs = venv.step(vact)[0]


def test_leader_estimate_field_is_preferred() -> None:
    layout = {
        "leader_measurement": slice(0, 3),
        "leader_visible": slice(3, 4),
        "pose": slice(4, 7),
        "velocity": slice(7, 9),
        "slot": slice(9, 12),
        "leader_estimate": slice(12, 17),
    }
    env = SimpleNamespace(
        obs_layout=layout,
        possible_agents=["follower_0"],
        config=formation_env.parallel_env().config,
    )
    ex = expert_policy("approx_linearization", env)
    row = np.zeros(17)
    row[9:12] = [1.0, np.pi / 2, 0.0]
    row[12:17] = [2.0, 3.0, 0.5, 0.3, 0.05]
    st = ex.pair_state(row[None])
    np.testing.assert_allclose(st.leader_pose[0], [2.0, 3.0, 0.5])
    np.testing.assert_allclose(st.leader_vel[0], [0.3, 0.05])


def test_uncertain_turn_rate_is_fed_forward_softer() -> None:
    """k = ω̂² / (ω̂² + c σ_ω²): unchanged when σ_ω = 0, halved at c σ_ω² = ω̂², none for
    a lost leader; v and the pose untouched; c = 0 switches it off."""
    layout = {"leader_measurement": slice(0, 3), "leader_visible": slice(3, 4),
              "pose": slice(4, 7), "velocity": slice(7, 9), "slot": slice(9, 12),
              "leader_estimate": slice(12, 17), "leader_estimate_var": slice(17, 22)}
    env = SimpleNamespace(obs_layout=layout, possible_agents=["follower_0"],
                          config=formation_env.parallel_env().config)
    rows = np.zeros((4, 22))
    rows[:, 9:12] = [1.0, np.pi / 2, 0.0]
    rows[:, 12:17] = [2.0, 3.0, 0.5, 0.3, 0.05]
    var_w = np.array([0.0, 0.05**2 / 4.0, 1e6, 0.05**2])  # c = 4: k = 1, 1/2, ~0, 1/5
    rows[:, 21] = var_w
    rows[:, 20] = 1e6  # a very uncertain v is not shrunk
    st = expert_policy("hybrid", env).pair_state(rows)
    np.testing.assert_allclose(st.leader_vel[:, 1], [0.05, 0.025, 0.0, 0.01], atol=1e-9)
    np.testing.assert_allclose(st.leader_vel[:, 0], 0.3)
    np.testing.assert_allclose(st.leader_pose, np.tile([2.0, 3.0, 0.5], (4, 1)))
    off = expert_policy("hybrid", env, feedforward_shrinkage=0.0).pair_state(rows)
    np.testing.assert_allclose(off.leader_vel[:, 1], 0.05)
    zero = rows.copy()
    zero[:, 16] = 0.0  # ω̂ = 0, σ_ω = 0: 0/0 is k = 1, ω stays 0
    assert np.all(expert_policy("hybrid", env).pair_state(zero[:1]).leader_vel[:, 1] == 0.0)
    with pytest.raises(ValueError, match=r"feedforward_shrinkage must be a finite float >= 0, got -1"):
        expert_policy("hybrid", env, feedforward_shrinkage=-1.0)


def test_bad_names_and_layouts_raise() -> None:
    env = _env()
    with pytest.raises(ValueError, match="expert name must be one of"):
        expert_policy("pid", env)
    with pytest.raises(TypeError):
        expert_policy("static_fl", env, ofset=0.2)
    bad = SimpleNamespace(
        obs_layout={"pose": slice(0, 3)}, possible_agents=["follower_0"], config=env.config
    )
    with pytest.raises(ValueError, match="obs_layout lacks the field 'leader_measurement'"):
        expert_policy("lyapunov", bad)
    assert set(EXPERTS) >= {"approx_linearization", "lyapunov", "static_fl", "dynamic_fl", "hybrid"}


def test_act_batch_restarts_the_dynamic_extension_of_reset_worlds_only():
    import formation_env
    from controllers import expert_policy

    venv = formation_env.vector_env(3, leader_info="communicated", n_followers=2)
    obs, _ = venv.reset(seed=0)
    expert = expert_policy("dynamic_fl", venv)
    for _ in range(30):
        obs, *_ = venv.step(expert.act_batch(obs))
    held = expert.controller.xi.copy()
    expert.controller.reset(np.array([[False, False], [True, True], [False, False]]))
    assert np.isnan(expert.controller.xi[1]).all()
    np.testing.assert_array_equal(expert.controller.xi[[0, 2]], held[[0, 2]])
    done = np.array([False, True, False])
    expert.act_batch(obs, done=done)
    assert np.all(np.isfinite(expert.controller.xi))
