"""The leader-state observation wrappers on the formation env."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import controllers  # noqa: F401  registers expert="hybrid" (also without entry points)
import estimators
from formation_env import formation_v1
from formation_env.vector import FormationVectorEnv


@pytest.mark.parametrize(("filt", "ego"), [("srukf", False), ("ekf", False), ("ekf", True)])
def test_parallel_api(filt, ego):
    env = formation_v1.parallel_env(leader="vc_wd", ego_obs=ego)
    wrapped = estimators.LeaderStateEstimator(env, filt)
    assert ("slot_estimate_ego" in wrapped.obs_layout) == ego
    parallel_api_test(wrapped, num_cycles=30)


def test_layout_space_and_estimate_track_truth():
    env = estimators.LeaderStateEstimator(
        formation_v1.parallel_env(leader="vc_wc", expert="hybrid")
    )
    obs, infos = env.reset(seed=1)
    L = env.obs_layout
    assert L["leader_estimate"] == slice(30, 35) and L["leader_estimate_var"] == slice(35, 40)
    space = env.observation_space("follower_0")
    assert space is env.observation_space("follower_1") and space.shape == (40,)
    errs = []
    for k in range(300):
        obs, _, _, _, infos = env.step({a: infos[a]["expert_action"] for a in env.agents})
        assert all(space.contains(o) for o in obs.values())
        errs.append([infos[a]["estimator"]["error"] for a in env.agents])
    rms = np.sqrt(np.mean(np.square(errs)[100:], axis=(0, 1)))
    assert np.all(rms < [0.1, 0.1, 0.06, 0.03, 0.03]), rms  # x, y, θ, v, ω
    rep = infos["follower_2"]["estimator"]
    np.testing.assert_allclose(
        obs["follower_2"][L["leader_estimate"]], rep["estimate"], rtol=1e-6, atol=1e-5
    )
    np.testing.assert_allclose(
        obs["follower_2"][L["leader_estimate_var"]], np.diag(rep["cov"]), rtol=1e-5, atol=1e-9
    )
    assert np.isfinite(rep["nis"]) and rep["nis"] >= 0.0


def test_thesis_noise_and_bad_filter():
    with pytest.raises(ValueError, match="name must be one of"):
        estimators.LeaderStateEstimator(formation_v1.parallel_env(), "kf")
    env = estimators.LeaderStateEstimator(formation_v1.parallel_env(), "ukf", noise="thesis")
    assert env._tracker.filter.model.R_sqrt[0, 0] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="wrapped twice"):
        estimators.LeaderStateEstimator(env)


def test_vector_wrapper_matches_parallel_wrapper():
    venv = estimators.VectorLeaderStateEstimator(
        FormationVectorEnv(2, leader="vd_wd", max_cycles=40)
    )
    penv = estimators.LeaderStateEstimator(formation_v1.parallel_env(leader="vd_wd", max_cycles=40))
    vobs, vinfo = venv.reset(seed=3)
    pobs, _ = penv.reset(seed=3)
    assert vobs.shape == (2, 5, 40) and venv.single_observation_space.shape == (40,)
    zero = np.zeros((2, 5, 2), np.float32)
    for k in range(45):  # past the auto-reset at 40 steps
        vobs, _, _, trunc, vinfo = venv.step(zero)
        if k < 40:
            pobs, *_ = penv.step({a: zero[0, i] for i, a in enumerate(penv.agents)})
            # the ended episode's last observation carries its estimate fields too
            last = vinfo["final_obs"][0] if k == 39 else vobs[0]
            np.testing.assert_allclose(last, np.stack(list(pobs.values())), rtol=1e-5, atol=1e-5)
    assert vinfo["estimator"]["estimate"].shape == (2, 5, 5)
    assert np.all(np.isfinite(vobs))


def test_wrappers_pickle_mid_episode():
    import pickle

    env = estimators.LeaderStateEstimator(formation_v1.parallel_env(leader="vc_wc"))
    env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in env.agents}
    env.step(acts)
    clone = pickle.loads(pickle.dumps(env))
    o1, o2 = env.step(acts)[0], clone.step(acts)[0]
    assert all(np.array_equal(o1[a], o2[a]) for a in o1)
    venv = estimators.VectorLeaderStateEstimator(FormationVectorEnv(2, leader="vc_wc"))
    venv.reset(seed=0)
    vclone = pickle.loads(pickle.dumps(venv))
    zero = np.zeros((2, 5, 2), np.float32)
    np.testing.assert_array_equal(venv.step(zero)[0], vclone.step(zero)[0])


def test_estimate_stays_in_its_space_when_the_leader_is_never_seen():
    """30,000 predict-only steps (50 min at dt 0.1 s): the x variance passes 1e6 m²
    after about 29,000; the published row saturates there and stays in the space."""
    wrapped = estimators.VectorLeaderStateEstimator(FormationVectorEnv(1, n_followers=2))
    obs, _ = wrapped.reset(seed=0)
    space = wrapped.single_observation_space
    L = wrapped.obs_layout
    rows = wrapped.env.reset(seed=0)[0].copy()
    rows[..., L["leader_visible"]] = 0.0
    rows[..., L["leader_measurement"]] = 0.0
    tracker = wrapped._tracker
    belief = tracker.initial(rows)
    for k in range(1, 30_001):
        belief, nis = tracker.step(belief, rows)
        if k % 5000 == 0:
            out = tracker.augment(rows, belief)
            assert all(space.contains(row) for row in out[0]), k
    assert np.isnan(nis).all()  # predict only, never updated
    var = tracker.estimate(belief)[1]
    assert var.max() > 1e6  # the filter's own variance has passed the bound ...
    published = out[0, :, L["leader_estimate_var"]]
    assert published.max() == np.float32(1e6)  # ... and the observation saturates at it
    np.testing.assert_array_equal(published[var[0] < 1e6], var[0][var[0] < 1e6].astype(np.float32))


def test_ego_obs_adds_the_estimate_in_the_own_frame_closer_to_the_slot_than_the_measurement():
    from controllers import expert_policy
    from formation_env.tasks import get_task

    cfg = {**get_task("keep_measured").env_config(), "max_cycles": 300, "warmup_steps": 50}
    bare = estimators.VectorLeaderStateEstimator(FormationVectorEnv(1, leader="vc_wc"), "ekf")
    assert "leader_estimate_ego" not in bare.obs_layout  # without ego_obs: as before
    assert bare.single_observation_space.shape == (40,)
    env = estimators.VectorLeaderStateEstimator(FormationVectorEnv(2, **cfg), "ekf")
    L = env.obs_layout
    assert L["leader_estimate_ego"] == slice(42, 47) and L["slot_estimate_ego"] == slice(47, 49)
    assert env.single_observation_space.shape == (49,)
    pol = expert_policy("blended_hybrid", env)
    obs, _ = env.reset(seed=4)
    est_err, meas_err = [], []
    for k in range(250):
        obs, _, _, _, infos = env.step(pol.act_batch(obs))
        assert env.single_observation_space.contains(obs[0, 0])
        sim = env.env.sim
        own = sim.pose[:, 1:]  # the followers' true poses
        dx = sim.slot_xy - own[..., :2]
        c, s = np.cos(own[..., 2]), np.sin(own[..., 2])
        truth = np.stack([c * dx[..., 0] + s * dx[..., 1], -s * dx[..., 0] + c * dx[..., 1]], -1)
        if k >= 100:
            est_err.append(obs[..., L["slot_estimate_ego"]] - truth)
            meas_err.append(obs[..., L["slot_ego"]] - truth)
    rows = obs[0, 2]  # the estimate itself, rotated by the measured own pose
    x, y, th = rows[L["leader_estimate"]][:3] - rows[L["pose"]]
    c, s = np.cos(rows[L["pose"]][2]), np.sin(rows[L["pose"]][2])
    np.testing.assert_allclose(
        rows[L["leader_estimate_ego"]],
        [c * x + s * y, -s * x + c * y, np.angle(np.exp(1j * th)), *rows[L["leader_estimate"]][3:]],
        atol=1e-4,
    )
    est_rms, meas_rms = np.sqrt(np.mean(np.square(est_err))), np.sqrt(np.mean(np.square(meas_err)))
    assert est_rms < 0.1 and est_rms < 0.5 * meas_rms, (est_rms, meas_rms)
