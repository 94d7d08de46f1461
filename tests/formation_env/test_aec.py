"""The AEC forms (``env()``, ``raw_env()``) keep the parallel env's action contract."""

import numpy as np
import pytest

import formation_env

FORMS = {"env": formation_env.env, "raw_env": formation_env.raw_env}
KW = {"n_followers": 3, "max_cycles": 5}


def _cycle(aec, action):
    for _ in range(aec.num_agents):
        aec.step(action)


@pytest.mark.parametrize("make", FORMS.values(), ids=FORMS.keys())
def test_float64_and_out_of_range_actions_step_like_the_parallel_env(make):
    aec, par = make(**KW), formation_env.parallel_env(**KW)
    aec.reset(seed=3)
    par.reset(seed=3)
    for act in (np.array([0.3, -0.2]), np.array([2.5, -7.0]), [1, 0]):  # float64, clipped, ints
        _cycle(aec, act)
        obs, rew, *_ = par.step({a: np.clip(act, -1.0, 1.0) for a in par.agents})
        for a in par.possible_agents:
            np.testing.assert_array_equal(aec.observe(a), obs[a])
            assert aec.rewards[a] == rew[a]


@pytest.mark.parametrize("make", FORMS.values(), ids=FORMS.keys())
@pytest.mark.parametrize(
    ("bad", "error", "match"),
    [
        (np.array([np.nan, 0.0]), ValueError, "action of agent 'follower_1' is not finite"),
        ([0.0, np.inf], ValueError, "action of agent 'follower_1' is not finite"),
        (np.zeros(3), ValueError, r"action of agent 'follower_1' must have shape \(2,\)"),
        (None, ValueError, "action of agent 'follower_1' is None"),
        ("go", TypeError, "action of agent 'follower_1' must be real numbers"),
        (np.array([1j, 0]), TypeError, "action of agent 'follower_1' must be real numbers"),
        (np.ma.masked_array([0.1, 0.2], [True, False]), ValueError, "masked entries"),
    ],
)
def test_a_rejected_action_names_the_agent_and_is_not_kept(make, bad, error, match):
    aec, par = make(**KW), formation_env.parallel_env(**KW)
    aec.reset(seed=1)
    par.reset(seed=1)
    ok = np.array([0.4, 0.1], np.float32)
    aec.step(ok)  # follower_0
    with pytest.raises(error, match=match):
        aec.step(bad)  # follower_1
    assert aec.agent_selection == "follower_1"  # the same agent acts again
    aec.step(ok)
    aec.step(ok)  # follower_2: the cycle completes with valid actions only
    assert aec.agent_selection == "follower_0"
    obs, *_ = par.step({a: ok for a in par.agents})
    np.testing.assert_array_equal(aec.observe("follower_1"), obs["follower_1"])
    _cycle(aec, ok)  # and the next cycle too


@pytest.mark.parametrize("make", FORMS.values(), ids=FORMS.keys())
def test_a_cycle_the_parallel_step_rejects_is_dropped(make, monkeypatch):
    aec = make(**KW)
    aec.reset(seed=0)
    par = aec.unwrapped
    real_step = par.step
    state = {"fail": True}

    def maybe_fail(actions):
        if state.pop("fail", False):
            raise ValueError("rejected by the parallel env")
        return real_step(actions)

    monkeypatch.setattr(par, "step", maybe_fail)
    aec.step([0.1, 0.1])
    aec.step([0.1, 0.1])
    with pytest.raises(ValueError, match="rejected by the parallel env"):
        aec.step([0.1, 0.1])
    assert aec.agent_selection == "follower_0"  # the cycle starts again, nothing kept
    _cycle(aec, [0.5, 0.0])
    ref = formation_env.parallel_env(**KW)
    ref.reset(seed=0)
    obs, *_ = ref.step({a: np.array([0.5, 0.0]) for a in ref.agents})
    np.testing.assert_array_equal(aec.observe("follower_2"), obs["follower_2"])


@pytest.mark.parametrize("make", FORMS.values(), ids=FORMS.keys())
def test_step_before_reset_and_after_the_end_raise(make):
    aec = make(**KW)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step"):
        aec.step([0.0, 0.0])
    aec.reset(seed=0)
    for _ in range(KW["max_cycles"]):
        _cycle(aec, [0.0, 0.0])
    assert all(aec.truncations.values())
    with pytest.raises(ValueError, match="its final step takes None"):
        aec.step([0.0, 0.0])
    for _ in range(aec.num_agents):
        aec.step(None)
    assert aec.agents == []
    with pytest.raises(RuntimeError, match="the episode has ended"):
        aec.step(None)
    with pytest.raises(RuntimeError, match="the episode has ended"):
        aec.step([0.0, 0.0])
    aec.reset(seed=0)  # and a reset starts a new episode
    _cycle(aec, [0.0, 0.0])
