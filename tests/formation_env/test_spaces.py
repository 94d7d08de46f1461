"""Observation and state spaces: bounds from the map and sensors, and every value inside."""

import numpy as np
import pytest

import formation_env
from formation_env import CommConfig, SensorNoise
from formation_env.env import NOISE_SIGMAS

COMM = CommConfig(delay=3, dropout=0.2, pos_std=0.3, theta_std=0.1, v_std=0.05, w_std=0.05,
                  acc_std=0.2)


def _inside(space, x):
    return np.all(space.low <= x) and np.all(x <= space.high)


def _where_outside(space, layout, x):
    bad = np.flatnonzero(np.any((x < space.low) | (x > space.high), axis=tuple(range(x.ndim - 1))))
    return [name for name, sl in layout.items() if any(sl.start <= j < sl.stop for j in bad)]


@pytest.mark.parametrize(
    "cfg",
    [
        {"scenario": "open"},
        {"scenario": "obstacles", "leader": "random"},
        {"scenario": "corridor", "leader": "route", "formation": "column", "n_followers": 3},
        {"scenario": "office", "leader": "route", "formation": "wedge", "n_followers": 3},
        {"scenario": "corridor", "leader": "agent", "formation": "column", "n_followers": 2,
         "sensor_noise": SensorNoise(pose_xy_std=0.3)},
    ],
    ids=["open", "obstacles", "corridor", "office", "corridor-agent-noisy-pose"],
)
def test_ten_thousand_noisy_steps_stay_inside_the_spaces(cfg):
    B, T = 20, 500  # 10,000 world-steps with the default motion and sensor noise
    venv = formation_env.vector_env(B, leader_info="communicated", comm=COMM, max_cycles=200,
                                    **cfg)
    state_space = formation_env.parallel_env(leader_info="communicated", comm=COMM, **cfg).state_space
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(0)
    space, layout = venv.single_observation_space, venv.obs_layout
    for _ in range(T):
        obs, *_ = venv.step(rng.uniform(-1.2, 1.2, (B, venv.num_agents, 2)))
        assert _inside(space, obs), _where_outside(space, layout, obs)
        assert _inside(state_space, venv.state())


def test_open_map_bound_holds_when_every_robot_drives_straight_at_full_speed():
    env = formation_env.parallel_env(leader="agent", n_followers=3, dt=0.5, max_cycles=300,
                                     formation="line", spawn_theta_std=0.0)
    space, L = env.observation_space("leader_0"), env.obs_layout
    env.reset(seed=0)
    for _ in range(300):
        obs, *_ = env.step({a: np.array([1.0, 0.0]) for a in env.agents})
        for a in env.possible_agents:
            assert _inside(space, obs[a]), (a, _where_outside(space, L, obs[a][None]))
        assert _inside(env.state_space, env.state())
    assert np.all(env.sim.pose[0, :, 0] > 0.9 * 0.6 * 150)  # each covered the distance


def test_bounds_come_from_the_map_and_the_sensors():
    env = formation_env.parallel_env(scenario="office", leader_info="communicated",
                                     formation="wedge", n_followers=3)
    space, L = env.observation_space("follower_0"), env.obs_layout
    m = np.float32(NOISE_SIGMAS * env.config.sensor.pose_xy_std)
    np.testing.assert_allclose(space.low[L["pose"]], [-m, -m, -np.pi], rtol=1e-6)
    np.testing.assert_allclose(space.high[L["pose"]], [20 + m, 14 + m, np.pi], rtol=1e-6)
    son = env.config.sonar
    np.testing.assert_allclose(space.low[L["sonar"]], son.min_range)
    np.testing.assert_allclose(space.high[L["sonar"]], son.max_range)
    assert space.high[L["leader_measurement"]][0] == pytest.approx(
        son.max_range + NOISE_SIGMAS * env.config.sensor.range_std, rel=1e-6)
    assert space.high[L["goal"]][0] == pytest.approx(np.hypot(20 + 2 * m, 14 + 2 * m), rel=1e-6)
    np.testing.assert_allclose(env.state_space.high[:2], [20, 14])
    for sp in (space, env.state_space):
        assert np.all(np.isfinite(sp.low)) and np.all(np.isfinite(sp.high))
        assert np.all(sp.high > sp.low)  # normalisers divide by high - low
    op = formation_env.parallel_env().observation_space("follower_0")
    assert np.all(np.abs(op.high) < 300) and np.all(np.abs(op.low) < 300)  # open: finite reach


def test_supersuit_normalize_obs_maps_positions_and_ranges_sensibly():
    ss = pytest.importorskip("supersuit")
    par = formation_env.parallel_env(scenario="office", leader="route", formation="wedge",
                                     n_followers=3, leader_info="communicated")
    L, sp = par.obs_layout, par.observation_space("follower_0")
    env = ss.normalize_obs_v0(par, env_min=0.0, env_max=1.0)
    norm, _ = env.reset(seed=0)
    raw = par.sim.observations()[0]
    for i, a in enumerate(par.possible_agents):
        x = norm[a]
        assert np.all(np.isfinite(x)) and np.all((x >= 0) & (x <= 1))
        xi = L["pose"].start
        np.testing.assert_allclose(x[xi], (raw[i, xi] - sp.low[xi]) / (sp.high[xi] - sp.low[xi]),
                                   rtol=1e-5)
    xi, ri = L["pose"].start, L["leader_measurement"].start
    scale = sp.high - sp.low
    assert 0.2 / scale[xi] > 0.009  # 0.2 m of x moves the normalised value by ~1 %
    assert 0.2 / scale[ri] > 0.025  # 0.2 m of leader range by ~2.6 %
    assert (0.2 - sp.low[xi]) / scale[xi] == pytest.approx(0.0158, abs=1e-3)  # x = 0.2 m
