"""Collisions, maps, leader profiles, the communication channel, and a long soak."""

import numpy as np
import pytest
from comm_channel import assert_sent_states_are_delayed, delayed_channel_env

import formation_env
from formation_env import CommConfig, kernels
from formation_env.profiles import PROFILES, profile_command
from formation_env.world import MAPS, load_map


def penetration(sim):
    """Largest overlap of any robot with a robot, circle or wall [m]."""
    r = sim.config.robot.radius
    worst = 0.0
    for b in range(sim.B):
        p = sim.pose[b, :, :2]
        d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1)) + np.eye(sim.R) * 1e9
        worst = max(worst, 2 * r - d.min())
        if sim.circles.shape[1]:
            c = sim.circles[b]
            dc = np.hypot(*(p[:, None] - c[None, :, :2]).transpose(2, 0, 1)) - c[None, :, 2]
            worst = max(worst, r - dc.min())
        for x1, y1, x2, y2 in sim.segments:
            e = np.array([x2 - x1, y2 - y1])
            u = np.clip(((p - [x1, y1]) @ e) / (e @ e), 0, 1)
            q = np.array([x1, y1]) + u[:, None] * e
            worst = max(worst, r - np.hypot(*(p - q).T).min())
    return worst


def test_driving_into_walls_never_penetrates_and_counts_collisions():
    venv = formation_env.vector_env(
        8, scenario="office", formation="wedge", n_followers=3, leader="agent", max_cycles=2000
    )
    venv.reset(seed=0)
    full = np.tile([1.0, 0.0], (8, venv.num_agents, 1))  # straight ahead at full speed
    worst = 0.0
    for _ in range(400):
        _, rew, _, _, infos = venv.step(full)
        worst = max(worst, penetration(venv.sim))
    assert worst < 1e-6  # no robot ends a step inside another body, even jammed in corners
    assert infos["collisions"].sum() > 0
    in_contact = venv.sim.contact[:, 1:]  # followers: every other reward term is <= 0
    assert np.all(rew[:, 1:][in_contact] <= -1.0 + 1e-9)


def test_two_robots_pushed_apart_symmetrically():
    pose = np.array([[[0.0, 0.0, 0.0], [0.4, 0.0, np.pi]]])  # 0.2 m overlap, at rest
    still = np.zeros((1, 2, 2))
    contact = np.zeros((1, 2), bool)
    kernels.move(
        pose, still.copy(), still.copy(), still, still, np.array([0.6, 0.75, 0.3, 0.8]),
        np.zeros(2), 0.1, np.zeros((1, 0, 3)), np.zeros((0, 4)), 0.3, 4, contact,
    )  # fmt: skip
    np.testing.assert_allclose(pose[0, :, 0], [-0.1, 0.5])  # half the overlap each
    assert contact.all()


@pytest.mark.parametrize("name", MAPS)
def test_maps_load_and_spawn(name):
    m = load_map(name)
    assert m.segments.shape[1] == 4 and m.circles.shape[1] == 3
    env = formation_env.parallel_env(scenario=name)
    env.reset(seed=0)
    assert penetration(env.sim) <= 0.0


def test_office_is_about_20_by_14_with_rooms_and_obstacles():
    m = load_map("office")
    xmin, xmax, ymin, ymax = m.bounds
    assert (xmax - xmin, ymax - ymin) == (20.0, 14.0)
    assert len(m.segments) >= 12 and len(m.circles) >= 5 and m.goal is not None


def test_obstacles_map_is_seeded_per_episode():
    env = formation_env.parallel_env(scenario="obstacles", leader="vc_wc")
    env.reset(seed=1)
    a = env.sim.circles.copy()
    env.reset(seed=1)
    np.testing.assert_array_equal(a, env.sim.circles)
    env.reset(seed=2)
    assert not np.array_equal(a, env.sim.circles)


def test_route_leader_reaches_the_office_goal_but_alone_does_not_end_the_episode():
    env = formation_env.parallel_env(
        scenario="office", formation="column", n_followers=1, max_cycles=2000, leader="route"
    )
    env.reset(seed=0)
    follow = {"follower_0": np.zeros(2, np.float32)}  # the follower stays at the start
    reached_at = None
    for step in range(1600):
        _, _, term, trunc, infos = env.step(follow)
        assert not (term["follower_0"] or trunc["follower_0"])  # no team arrival
        if reached_at is None and infos["follower_0"]["goal_reached"]:
            reached_at = step
        assert not infos["follower_0"]["team_arrived"]
    assert reached_at is not None and reached_at < 1500
    assert infos["follower_0"]["goal_reached"]  # the leader waits at the goal
    assert infos["follower_0"]["slot_error"] > 5.0


@pytest.mark.parametrize("name", ["vc_wc", "vd_wc", "vc_wd", "vd_wd", "mix"])
def test_profiles_stay_inside_the_limits(name):
    t = np.arange(0, 600, 0.1)
    v, w = profile_command(name, t)
    assert np.all((0.1 <= v) & (v <= 0.45)) and np.all(np.abs(w) <= 0.15)


def test_mix_runs_the_four_profiles_in_order():
    v, w = profile_command("mix", np.array([10.0, 70.0, 130.0, 190.0, 250.0]))
    for k, name in enumerate(["vc_wc", "vd_wc", "vc_wd", "vd_wd", "vc_wc"]):
        ev, ew = profile_command(name, np.array([10.0]))
        assert (v[k], w[k]) == pytest.approx((ev[0], ew[0]))


def test_random_profile_is_seeded_smooth_and_bounded():
    env = formation_env.parallel_env(leader="random", motion_noise=False, max_cycles=3000)
    seen = []
    for seed in (4, 4, 5):
        env.reset(seed=seed)
        vs = []
        for _ in range(3000):
            _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
            vs.append(infos["follower_0"]["leader_state"][3:5])
        seen.append(np.array(vs))
    np.testing.assert_array_equal(seen[0], seen[1])
    assert not np.array_equal(seen[0], seen[2])
    v, w = seen[0][100:].T
    assert v.min() >= 0.1 and v.max() <= 0.45 and np.abs(w).max() <= 0.15
    assert np.abs(np.diff(v)).max() < 0.01  # smooth: well inside a_max dt = 0.03


def test_user_callable_leader_and_warmup():
    calls = []

    def leader(state, t):
        calls.append(t.copy())
        return 0.2, -0.1

    env = formation_env.parallel_env(leader=leader, warmup_steps=5, motion_noise=False)
    env.reset(seed=0)
    for _ in range(40):
        _, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert calls[0].shape == (1,) and calls[0][0] == pytest.approx(-0.5)
    assert infos["follower_0"]["leader_state"][3:5] == pytest.approx([0.2, -0.1])


def test_communication_delay_dropout_and_noise():
    env = delayed_channel_env(3, leader="vd_wd", n_followers=1)
    assert_sent_states_are_delayed(env, 3, 30, lambda agents: {"follower_0": np.zeros(2)})
    L = env.obs_layout["leader_state"]
    lossy = formation_env.parallel_env(
        leader_info="communicated", n_followers=1, comm=CommConfig(dropout=0.5, pos_std=0.1)
    )
    lossy.reset(seed=0)
    msgs = [lossy.step({"follower_0": np.zeros(2)})[0]["follower_0"][L][0] for _ in range(400)]
    repeats = np.mean(np.diff(msgs) == 0.0)
    assert 0.4 < repeats < 0.6  # half the messages lost: the last one is kept


def test_profile_names_are_documented():
    from formation_env import profiles

    for name in PROFILES:
        assert f"``{name}``" in profiles.__doc__


@pytest.mark.slow
def test_long_random_soak_has_no_nan_or_error():
    venv = formation_env.vector_env(
        100,
        scenario="office",
        formation="wedge",
        n_followers=5,
        leader="agent",
        max_cycles=250,
        leader_info="communicated",
    )
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(0)
    collisions = 0
    for _ in range(1000):  # 100 worlds x 1000 steps = 1e5 env-steps, with auto-resets
        acts = rng.uniform(-1.2, 1.2, (100, venv.num_agents, 2))
        obs, rew, term, trunc, infos = venv.step(acts)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        collisions += int(infos["collisions"].sum())
    assert np.all(venv.single_observation_space.low <= obs.min(axis=(0, 1)))
    assert np.all(obs.max(axis=(0, 1)) <= venv.single_observation_space.high)
    assert collisions > 0


def test_registered_leader_plugin_is_built_from_a_context_not_the_simulator(monkeypatch):
    from formation_env import registry
    from formation_env.profiles import LeaderContext

    built = []

    def factory(context):
        built.append(context)
        return lambda state, t: (np.full(len(t), 0.1), np.zeros(len(t)))

    monkeypatch.setattr(registry.LEADERS, "factories", dict(registry.LEADERS.factories))
    registry.register_leader("test_plugin", factory)
    assert "test_plugin" in registry.leader_names()
    env = formation_env.parallel_env(leader="test_plugin", n_followers=1, motion_noise=False)
    env.reset(seed=0)
    for _ in range(10):
        _, _, _, _, infos = env.step({"follower_0": np.zeros(2)})
    assert built and isinstance(built[0], LeaderContext)
    assert built[0].num_worlds == 1 and built[0].layout == env.sim.layout
    assert infos["follower_0"]["leader_state"][3] == pytest.approx(0.1)
    for taken in ("vc_wc", "agent"):
        with pytest.raises(ValueError, match=f"leader name '{taken}' is built in"):
            registry.register_leader(taken, factory)
    with pytest.raises(TypeError, match="leader factory for 'x' must be callable"):
        registry.register_leader("x", "module:attr")
