"""Every config and step error, with its message."""

import numpy as np
import pytest

import formation_env
from formation_env import CommConfig, FormationConfig, RobotConfig, SonarConfig


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"scenario": "moon"}, r"scenario must be one of .*'office'.*got 'moon'"),
        ({"formation": "blob"}, r"formation must be one of .*got 'blob'"),
        ({"formation": [(1.0,)]}, r"formation must be a shape name or a non-empty list"),
        ({"formation": [(1.0, 0.0), (1.1, 0.0)]}, r"overlapping slots: robots 1 and 2"),
        ({"formation": [(0.2, np.pi)]}, r"overlapping slots: robots 0 and 1"),
        ({"formation": [(-1.0, np.pi)]}, r"d > 0"),
        (
            {"formation": [(1.0, 0.0)], "n_followers": 2},
            r"n_followers must equal the number of slots \(1\)",
        ),
        ({"formation": "table3_1", "n_followers": 6}, r"n_followers must be <= 5 .*got 6"),
        ({"n_followers": 0}, r"n_followers must be an int >= 1 or None, got 0"),
        ({"n_followers": -3}, r"n_followers must be an int >= 1 or None, got -3"),
        ({"n_followers": 2.5}, r"n_followers must be an int >= 1"),
        ({"leader": "zigzag"}, r"leader must be one of .*'vc_wc'.*got 'zigzag'"),
        ({"leader": 3}, r"leader must be a profile name, 'agent' or a callable, got 3"),
        (
            {"leader_info": "telepathy"},
            r"leader_info must be one of \('measured', 'communicated'\)",
        ),
        ({"dt": 0.0}, r"FormationConfig.dt must be a finite number > 0, got 0.0"),
        ({"dt": -0.1}, r"FormationConfig.dt must be a finite number > 0"),
        ({"dt": float("nan")}, r"FormationConfig.dt must be a finite number > 0, got nan"),
        ({"max_cycles": 0}, r"max_cycles must be an int >= 1, got 0"),
        ({"warmup_steps": -1}, r"warmup_steps must be an int >= 0, got -1"),
        ({"spawn_xy_std": -1.0}, r"spawn_xy_std must be a finite number >= 0"),
        ({"motion_noise": "yes"}, r"motion_noise must be a bool or a MotionNoise"),
        ({"sonar": 7}, r"FormationConfig.sonar must be a SonarConfig"),
        ({"leader_ids": [0, 2, 0, 0, 0]}, r"leader_ids\[1\] must be in \[0, 1\]"),
        ({"leader_ids": [0, 0]}, r"leader_ids must be 5 ints"),
        ({"expert": 5}, r"expert must be a name or None"),
    ],
)
def test_config_errors_name_the_field(overrides, match):
    with pytest.raises(ValueError, match=match):
        FormationConfig(**overrides)
    with pytest.raises(ValueError, match=match):
        formation_env.parallel_env(**overrides)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: RobotConfig(v_max=0), r"RobotConfig.v_max must be a finite number > 0, got 0"),
        (lambda: SonarConfig(min_range=8.0), r"SonarConfig.max_range must be > min_range"),
        (lambda: SonarConfig(rays_per_cone=0), r"SonarConfig.rays_per_cone must be an int >= 1"),
        (lambda: CommConfig(delay=-1), r"CommConfig.delay must be an int >= 0"),
        (lambda: CommConfig(dropout=1.0), r"CommConfig.dropout must be in \[0, 1\), got 1.0"),
    ],
)
def test_sub_config_errors(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_misspelt_override_fails_loudly():
    with pytest.raises(ValueError, match=r"unknown config field\(s\) \['n_folowers'\]"):
        formation_env.parallel_env(n_folowers=3)
    with pytest.raises(ValueError, match=r"unknown config field"):
        formation_env.vector_env(2, scenarioo="open")


def test_formation_that_does_not_fit_raises_instead_of_hanging():
    with pytest.raises(
        ValueError, match=r"could not place follower_\d+ without overlap .*spawn_max_tries=20"
    ):
        formation_env.parallel_env(
            scenario="corridor", formation="line", n_followers=5, spawn_max_tries=20
        ).reset(seed=0)


def test_render_mode_checked():
    with pytest.raises(ValueError, match=r"render_mode must be one of \['human', 'rgb_array'\]"):
        formation_env.parallel_env(render_mode="ascii")


@pytest.fixture
def env():
    e = formation_env.parallel_env(n_followers=2)
    e.reset(seed=0)
    return e


def zeros(env):
    return {a: np.zeros(2, np.float32) for a in env.agents}


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_names_the_agent(env, bad):
    acts = zeros(env)
    acts["follower_1"] = np.array([0.1, bad])
    with pytest.raises(ValueError, match=r"action of agent 'follower_1' is not finite"):
        env.step(acts)


def test_wrong_shape_and_unknown_agent(env):
    acts = zeros(env)
    acts["follower_0"] = np.zeros(3)
    with pytest.raises(
        ValueError, match=r"action of agent 'follower_0' must have shape \(2,\), got shape \(3,\)"
    ):
        env.step(acts)
    acts = zeros(env)
    acts["follower_9"] = np.zeros(2)
    with pytest.raises(ValueError, match=r"unknown agent 'follower_9'"):
        env.step(acts)
    with pytest.raises(ValueError, match=r"actions missing for agents \['follower_1'\]"):
        env.step({"follower_0": np.zeros(2)})
    with pytest.raises(ValueError, match=r"unknown agent 'ghost_0'"):
        env.observation_space("ghost_0")


def test_out_of_range_actions_are_clipped(env):
    a = env.step({"follower_0": np.array([5.0, -9.0]), "follower_1": np.array([1.0, -1.0])})
    b_env = formation_env.parallel_env(n_followers=2)
    b_env.reset(seed=0)
    b = b_env.step({"follower_0": np.array([1.0, -1.0]), "follower_1": np.array([1.0, -1.0])})
    for x, y in zip(a[0].values(), b[0].values()):
        np.testing.assert_array_equal(x, y)


def test_stepping_a_finished_episode_says_reset():
    e = formation_env.parallel_env(n_followers=1, max_cycles=2)
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        e.step({"follower_0": np.zeros(2)})
    e.reset(seed=0)
    e.step(zeros(e))
    _, _, _, trunc, _ = e.step(zeros(e))
    assert trunc["follower_0"] and e.agents == []
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        e.step({"follower_0": np.zeros(2)})


def test_vector_step_errors():
    v = formation_env.vector_env(2, n_followers=2)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        v.step(np.zeros((2, 2, 2)))
    v.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 2, 2\)"):
        v.step(np.zeros((2, 3, 2)))
    acts = np.zeros((2, 2, 2))
    acts[1, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"action of agent 'follower_1' in world 1 is not finite"):
        v.step(acts)


def test_leader_callable_returning_nan_is_caught():
    e = formation_env.parallel_env(n_followers=1, leader=lambda s, t: (np.nan, 0.0))
    e.reset(seed=0)
    with pytest.raises(ValueError, match=r"leader policy .<lambda>. returned a non-finite"):
        e.step({"follower_0": np.zeros(2)})
