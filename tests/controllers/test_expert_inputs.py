"""Experts on the inputs real runs produce: a leader not seen yet, dropouts, bad rows.

The measured-leader path (no ``leader_state``/``leader_estimate`` field) is the one with
state: the α-β tracker and the dynamic laws' extension ξ.
"""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from controllers import CONTROLLERS, EXPERT_NAMES, expert_policy, pair_state

SEEDS = 200


def _followers(env):
    return [a for a in env.possible_agents if a.startswith("follower_")]


#: Sonars of 2.5 m: the wedge's followers beyond the first two start out of range of
#: their leader (no follower starts behind a wall: the spawn keeps each in sight).
SHORT_SIGHT = dict(scenario="office", sonar=formation_env.SonarConfig(max_range=2.5))


def test_every_expert_is_finite_at_200_office_resets():
    """At an office reset with short sonars most followers do not see their leader
    (the tracker's placeholder for it is the follower's own pose, d = 0): every expert
    stays finite, in ``infos["expert_action"]`` and called directly, and the formation
    laws hold the followers that have no leader estimate still."""
    venv = formation_env.vector_env(SEEDS, expert="blended_hybrid", **SHORT_SIGHT)
    obs, vinfos = venv.reset(seed=0)  # world b == a single env reset with seed b
    assert np.isfinite(vinfos["expert_action"]).all()
    rows = venv.agents.index("follower_0") + np.arange(venv.sim.N)
    unseen = obs[:, rows, venv.obs_layout["leader_visible"]][..., 0] < 0.5
    assert unseen.any(axis=1).sum() >= 50  # the case is common, not hypothetical
    for name in EXPERT_NAMES:
        act = expert_policy(name, venv).act_batch(obs)[:, rows]
        assert np.isfinite(act).all(), name
        if name != "des":  # the DES supervisor has its own behaviour for a lost leader
            np.testing.assert_array_equal(act[unseen], 0.0)
            assert (np.abs(act[~unseen]).sum(axis=-1) > 0).mean() > 0.9, name
    env = formation_env.parallel_env(expert="blended_hybrid", **SHORT_SIGHT)
    for seed in range(SEEDS):
        _, infos = env.reset(seed=seed)
        label = np.stack([infos[a]["expert_action"] for a in _followers(env)])
        assert np.isfinite(label).all(), seed
        np.testing.assert_allclose(label, vinfos["expert_action"][seed, rows], atol=1e-6)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controllers_are_finite_with_the_leader_on_the_follower(name):
    """d = 0 (and d tiny) makes the linearizing laws' decoupling matrices singular;
    the command stays finite."""
    ctrl = CONTROLLERS[name]()
    pose = np.array([[1.0, 2.0, 0.3], [1.0, 2.0, -2.0], [1.0, 2.0, 0.3], [1.0, 2.0, 0.3]])
    leader = pose.copy()
    leader[2, 0] += 1e-12
    leader[3, :2] += 0.3 * np.array([np.cos(0.3), np.sin(0.3)])  # on the static law's point
    state = pair_state(
        leader, [[0.0, 0.0], [0.3, 0.1], [0.3, 0.0], [0.3, 0.0]], pose, [[1.5, np.pi, 0.0]] * 4,
        follower_vel=[[0.0, 0.0], [0.2, 0.0], [-0.3, 0.1], [0.1, 0.0]],
    )  # fmt: skip
    with np.errstate(divide="raise", invalid="raise"):  # no silent division by zero either
        for _ in range(3):
            v, w = ctrl(state, 0.1)
            assert np.isfinite(v).all() and np.isfinite(w).all()


@pytest.mark.parametrize("name", ["dynamic_fl", "blended_hybrid", "hybrid"])
def test_first_sighting_acts_like_a_fresh_expert(name):
    """A follower that waited for its leader starts from scratch when it sees it: its
    action equals a fresh expert's on the same observation (tracker and ξ restarted)."""
    env = formation_env.parallel_env(motion_noise=False, sensor_noise=False)
    obs, _ = env.reset(seed=4)
    vis, meas = env.obs_layout["leader_visible"], env.obs_layout["leader_measurement"]
    blind = {a: o.copy() for a, o in obs.items()}
    for o in blind.values():
        o[vis], o[meas] = 0.0, 0.0
    waited = expert_policy(name, env)
    for _ in range(5):
        act = waited(blind)
        assert all(np.array_equal(a, [0.0, 0.0]) for a in act.values())
        obs = env.step(act)[0]
    got = waited(obs)
    want = expert_policy(name, env)(obs)
    for a in got:
        np.testing.assert_array_equal(got[a], want[a])
        assert np.abs(got[a]).sum() > 0


def _run_with_bad_step(name, bad_step, corrupt, steps=260):
    """Run an expert on the env; at ``bad_step`` the expert first sees ``corrupt(obs)``.

    Returns the actions taken (the clean expert's when the corrupted call raised) and
    the error raised, if any."""
    env = formation_env.parallel_env(scenario="obstacles", max_cycles=steps + 5)
    obs, _ = env.reset(seed=7)
    expert = expert_policy(name, env)
    acts, error = [], None
    for k in range(steps):
        if k == bad_step:
            try:
                act = expert(corrupt(obs))
            except ValueError as exc:
                error = exc
                act = expert(obs)
        else:
            act = expert(obs)
        acts.append(np.stack(list(act.values())))
        obs = env.step(act)[0]
    return np.stack(acts), error


def _set(field, agent, value, visible=None):
    def corrupt(obs):
        out = {a: o.copy() for a, o in obs.items()}
        out[agent][formation_env.parallel_env().obs_layout[field]] = value
        if visible is not None:
            out[agent][formation_env.parallel_env().obs_layout["leader_visible"]] = visible
        return out

    return corrupt


@pytest.mark.parametrize("name", ["blended_hybrid", "dynamic_fl", "approx_linearization"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_leader_measurement_is_a_dropout(name, bad):
    """NaN/inf in leader_measurement counts as "not measured this step": the run is
    exactly the one where that step's leader_visible was 0, finite for 200 steps on."""
    k = 40
    acts, err = _run_with_bad_step(name, k, _set("leader_measurement", "follower_1", bad))
    ref, _ = _run_with_bad_step(name, k, _set("leader_measurement", "follower_1", 0.0, 0.0))
    assert err is None
    assert np.isfinite(acts).all() and acts[k + 1 :].shape[0] >= 200
    np.testing.assert_array_equal(acts, ref)


@pytest.mark.parametrize("name", ["blended_hybrid", "dynamic_fl", "static_fl"])
@pytest.mark.parametrize("field", ["pose", "velocity", "slot"])
def test_non_finite_own_field_raises_and_leaves_the_expert_untouched(name, field):
    """NaN in the follower's own fields raises naming agent and field; the expert's
    state is as before, so the run goes on exactly as if the bad row had not come."""
    k = 40
    acts, err = _run_with_bad_step(name, k, _set(field, "follower_2", np.nan))
    clean, _ = _run_with_bad_step(name, k, lambda obs: obs)
    assert err is not None
    assert "'follower_2'" in str(err) and f"field '{field}' must be finite" in str(err)
    assert np.isfinite(acts).all()
    np.testing.assert_array_equal(acts, clean)


def test_leader_state_field_is_checked_too():
    env = formation_env.parallel_env(leader_info="communicated")
    obs, _ = env.reset(seed=0)
    obs["follower_3"][env.obs_layout["leader_state"]][4] = np.inf
    with pytest.raises(ValueError, match=r"'follower_3': field 'leader_state' must be finite"):
        expert_policy("blended_hybrid", env)(obs)


def test_act_batch_names_the_world_and_keeps_the_other_worlds():
    venv = formation_env.vector_env(4, n_followers=3)
    obs, _ = venv.reset(seed=1)
    expert = expert_policy("dynamic_fl", venv)
    twin = expert_policy("dynamic_fl", venv)
    for _ in range(10):
        act = expert.act_batch(obs)
        np.testing.assert_array_equal(act, twin.act_batch(obs))
        obs = venv.step(act)[0]
    bad = obs.copy()
    bad[2, venv.agents.index("follower_1"), venv.obs_layout["pose"].start] = np.nan
    with pytest.raises(ValueError, match=r"'follower_1' in world 2: field 'pose' must be finite"):
        expert.act_batch(bad, done=np.array([True, False, False, False]))
    np.testing.assert_array_equal(expert.act_batch(obs), twin.act_batch(obs))


@pytest.mark.parametrize("width", [28, 29, 31, 37])
def test_act_batch_and_call_reject_other_observation_widths(width):
    venv = formation_env.vector_env(2)
    obs, _ = venv.reset(seed=0)
    assert obs.shape[-1] == 30
    expert = expert_policy("blended_hybrid", venv)
    wrong = np.zeros((2, venv.num_agents, width), np.float32)
    with pytest.raises(
        ValueError, match=rf"obs must have shape \(B, 5, 30\), got \(2, 5, {width}\)"
    ):
        expert.act_batch(wrong)
    env = formation_env.parallel_env()
    single, _ = env.reset(seed=0)
    single["follower_4"] = np.zeros(width, np.float32)
    with pytest.raises(
        ValueError, match=rf"'follower_4' must have shape \(30,\), got \({width},\)"
    ):
        expert_policy("lyapunov", env)(single)


def test_tracker_treats_a_non_finite_measurement_as_missing():
    from controllers import LeaderTracker

    z = np.array([[1.0, 2.0, 0.1], [3.0, -1.0, 2.0]])
    runs = []
    for bad in (np.array([np.nan, 0.0, 0.0]), None):
        tr = LeaderTracker(0.1)
        tr.update(z, np.array([True, True]))
        for k in range(1, 30):
            step = z + 0.03 * k * np.array([1.0, 0.5, 0.01])
            visible = np.array([True, True])
            if k == 10:
                if bad is None:
                    visible[0] = False
                else:
                    step[0] = bad
            out = tr.update(step, visible)
        runs.append(np.concatenate([*out, tr.seen[:, None]], axis=-1))
    assert np.isfinite(runs[0]).all()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_the_des_expert_names_a_missing_follower_and_a_non_finite_pose():
    env = formation_env.parallel_env(scenario="office")
    obs, _ = env.reset(seed=0)
    expert = expert_policy("des", env)
    with pytest.raises(ValueError, match=r"obs lacks the followers \['follower_1'\]"):
        expert({a: o for a, o in obs.items() if a != "follower_1"})
    obs["follower_2"][env.obs_layout["pose"]][0] = np.inf
    with pytest.raises(ValueError, match=r"obs of agent 'follower_2' in world 0 is not finite"):
        expert(obs)
