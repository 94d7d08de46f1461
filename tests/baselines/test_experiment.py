"""The shared experiment: profile schedule, config, rollout, summaries and results."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.experiment import (
    ExperimentConfig,
    ProfileSchedule,
    Results,
    make_policy_env,
    rollout,
    run_policy,
    summarize,
)
from formation_env.config import SensorNoise
from formation_env.profiles import profile_command


class _Still:
    """A policy that stands still and counts its calls."""

    def __init__(self) -> None:
        self.resets = self.calls = 0

    def reset(self) -> None:
        self.resets += 1

    def act_batch(self, obs):
        self.calls += 1
        return np.zeros((*obs.shape[:2], 2), np.float32)


SMALL = ExperimentConfig(profiles=("vc_wc", "vd_wd"), seeds=2, warmup_steps=2, steps=3)


def test_profile_schedule_drives_each_block_of_worlds() -> None:
    sched = ProfileSchedule(("vc_wc", "vd_wd"), seeds=2)
    t = np.full(4, 7.0)
    v, w = sched(np.zeros((4, 5)), t)
    v2, w2 = profile_command("vd_wd", t[:2])
    np.testing.assert_allclose(v, [0.3, 0.3, *v2])
    np.testing.assert_allclose(w, [0.05, 0.05, *w2])


def test_rollout_records_reset_and_every_step_from_the_base_seed() -> None:
    env, policy = make_policy_env(SMALL), _Still()
    first_obs = make_policy_env(SMALL).reset(seed=SMALL.base_seed)[0]

    def take(obs, info):
        return {"obs": obs, "pose": info["pose"], "seen": info["leader_visible"]}

    rec = rollout(env, policy, SMALL, take)
    T = SMALL.total_steps + 1
    assert rec["obs"].shape == (T, *first_obs.shape) and rec["obs"].dtype == np.float32
    assert rec["pose"].shape == (T, 4, 5, 3) and rec["seen"].dtype == bool
    np.testing.assert_array_equal(rec["obs"][0], first_obs)  # record 0 is the reset
    assert policy.resets == 1 and policy.calls == SMALL.total_steps
    assert not np.array_equal(rec["pose"][0], rec["pose"][-1])  # the worlds moved


def test_rollout_refuses_an_env_of_other_worlds() -> None:
    env = make_policy_env(ExperimentConfig(profiles=("vc_wc",), seeds=1, steps=2))
    with pytest.raises(ValueError, match=r"env must have 4 worlds \(P·S\), got 1"):
        rollout(env, _Still(), SMALL, lambda obs, info: {})


def test_run_policy_keeps_the_time_axis_and_slots() -> None:
    run = run_policy("still", _Still(), SMALL)
    np.testing.assert_allclose(run.time, (np.arange(6) - 2) * 0.1)
    assert run.leader.shape == (6, 4, 5) and run.err.shape == (6, 4, 5, 3)
    assert run.slots.shape == (5, 3) and run.offset is None


def test_config_refuses_bad_values() -> None:
    with pytest.raises(ValueError, match=r"ExperimentConfig\.controllers must be"):
        ExperimentConfig(controllers=())
    with pytest.raises(ValueError, match=r"ExperimentConfig\.profiles must not be empty"):
        ExperimentConfig(profiles=())
    with pytest.raises(ValueError, match=r"ExperimentConfig\.steps must be an int >= 1, got True"):
        ExperimentConfig(steps=True)
    with pytest.raises(ValueError, match=r"ExperimentConfig\.warmup_steps must be an int >= 0"):
        ExperimentConfig(warmup_steps=-1)
    with pytest.raises(ValueError, match=r"ExperimentConfig\.dt must be > 0 \[s\], got 0"):
        ExperimentConfig(dt=0)
    with pytest.raises(ValueError, match=r"ExperimentConfig\.sensor_scale must be > 0"):
        ExperimentConfig(sensor_scale=-1.0)


def test_env_kwargs_scale_the_sensor_only_when_it_is_on() -> None:
    assert SMALL.env_kwargs()["sensor_noise"] is True
    assert SMALL.env_kwargs("measured")["leader_info"] == "measured"
    kw = ExperimentConfig(sensor_scale=0.5).env_kwargs()
    base = SensorNoise()
    assert kw["sensor_noise"].range_std == pytest.approx(0.5 * base.range_std)
    assert kw["sensor_noise"].bearing_std == pytest.approx(0.5 * base.bearing_std)
    assert kw["sensor_noise"].orientation_std == pytest.approx(0.5 * base.orientation_std)
    assert (
        ExperimentConfig(sensor_noise=False, sensor_scale=0.5).env_kwargs()["sensor_noise"] is False
    )
    assert SMALL.env_kwargs()["max_cycles"] == SMALL.total_steps + 1  # no reset inside a run


def test_summarize_is_follower_mean_then_seed_stats() -> None:
    # (P, S, N) = (2, 2, 2): follower means [[1, 3], [10, 20]]
    x = np.array([[[0.0, 2.0], [2.0, 4.0]], [[10.0, 10.0], [20.0, 20.0]]])
    s = summarize({"a": x}, {"twice": lambda avg: 2.0 * avg["a"]})
    assert s["0"]["a"] == (2.0, 1.0) and s["1"]["a"] == (15.0, 5.0)
    # avg: the mean over profiles per seed [5.5, 11.5], then mean ± std over seeds
    assert s["avg"]["a"] == (8.5, 3.0)
    assert s["avg"]["twice"] == (17.0, 6.0)


def test_results_add_summarizes_with_its_combine() -> None:
    res = Results(SMALL, combine={"sum": lambda avg: avg["a"] + avg["b"]})
    m = {"a": np.ones((2, 2, 5)), "b": np.full((2, 2, 5), 2.0)}
    res.add("row", m, run="the run")
    res.add("other", m)
    assert list(res.summary) == ["row", "other"] and res.per_follower["row"] is m
    assert res.summary["row"]["avg"]["sum"] == (3.0, 0.0)
    assert res.runs == {"row": "the run"}
