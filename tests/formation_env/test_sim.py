"""The simulator: continuous collision, all-or-nothing resets, spawning, the channel."""

import numpy as np
import pytest
from comm_channel import assert_sent_states_are_delayed, delayed_channel_env

import formation_env
from formation_env import CommConfig, MotionNoise, RobotConfig, kernels
from formation_env.kinematics import unicycle_step


def _point_segment(p, a, b):
    """Distance from points p to segments a-b, all shape (..., 2)."""
    e = b - a
    u = np.clip(np.sum((p - a) * e, -1) / np.maximum(np.sum(e * e, -1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(a + u[..., None] * e - p, axis=-1)


def path_crosses_wall(p, q, segments):
    """Whether each straight path p -> q (n, 2) crosses or touches any wall (S, 4)."""
    a, b = p[:, None], q[:, None]
    c, d = segments[None, :, :2], segments[None, :, 2:]

    def side(u, v, w):
        return np.sign(
            (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1])
            - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])
        )

    proper = (side(a, b, c) * side(a, b, d) < 0) & (side(c, d, a) * side(c, d, b) < 0)
    touch = np.minimum.reduce(
        [
            _point_segment(a, c, d),
            _point_segment(b, c, d),
            _point_segment(c, a, b),
            _point_segment(d, a, b),
        ]
    )
    return np.any(proper | (touch < 1e-9), axis=-1)


def path_enters_circle(p, q, circles):
    """Whether each path p -> q (B, R, 2) comes inside any circle (B, K, 3) of its world."""
    if circles.shape[1] == 0:
        return np.zeros(p.shape[:2], bool)
    dist = _point_segment(circles[:, None, :, :2], p[:, :, None], q[:, :, None])
    return np.any(dist < circles[:, None, :, 2], axis=-1)


def penetration(sim):
    """Largest overlap of any robot with a wall or circle in any world [m]."""
    r = sim.config.robot.radius
    p = sim.pose[..., :2].reshape(-1, 2)
    seg = sim.segments
    worst = -np.inf
    if len(seg):
        worst = r - _point_segment(p[:, None], seg[None, :, :2], seg[None, :, 2:]).min()
    if sim.circles.shape[1]:
        c = sim.circles
        gap = (
            np.linalg.norm(sim.pose[:, :, None, :2] - c[:, None, :, :2], axis=-1) - c[:, None, :, 2]
        )
        worst = max(worst, r - gap.min())
    return worst


FAST = RobotConfig(v_max=5.0, a_max=50.0)
SLIP = MotionNoise(v_std=1.0)
ROBOTS = {
    "default": {},
    "fast": {"robot": FAST},
    "slip": {"motion_noise": SLIP},
    "fast+slip": {"robot": FAST, "motion_noise": SLIP},
}


@pytest.mark.parametrize("kind", list(ROBOTS))
@pytest.mark.parametrize("dt", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("scenario", ["corridor", "obstacles", "office"])
def test_no_robot_tunnels_through_walls_or_circles(scenario, dt, kind):
    B = 6
    venv = formation_env.vector_env(
        B,
        scenario=scenario,
        formation="column" if scenario == "corridor" else "wedge",
        n_followers=3,
        leader="agent",
        dt=dt,
        max_cycles=10**6,
        **ROBOTS[kind],
    )
    venv.reset(seed=1)
    sim = venv.sim
    rng = np.random.default_rng(0)
    acts = np.zeros((B, venv.num_agents, 2))
    acts[..., 0] = 1.0  # full speed ahead, turning now and then: into walls and circles
    moved = contacts = 0.0
    for k in range(100):
        if k % 8 == 0:
            acts[..., 1] = rng.uniform(-1, 1, (B, venv.num_agents))
        before = sim.pose[..., :2].copy()
        _, _, _, _, infos = venv.step(acts)
        live = ~infos["done"]  # worlds reset at their goal jump to the start
        after = sim.pose[live, :, :2]
        p, q = before[live].reshape(-1, 2), after.reshape(-1, 2)
        assert not path_crosses_wall(p, q, sim.segments).any(), f"wall crossed at step {k}"
        assert not path_enters_circle(before[live], after, sim.circles[live]).any()
        assert penetration(sim) < 1e-6
        moved += np.linalg.norm(q - p, axis=-1).sum()
        contacts += sim.contact.sum()
    assert contacts > 0  # the robots did hit things
    assert moved > 0.1 * B * sim.R * 100 * min(dt * 0.6, 1.0)  # and were not frozen


def move(pose, cmd, dt, *, segments=np.zeros((0, 4)), limits=(0.6, 0.75, 0.3, 0.8), slip=None):
    """One kernels.move of a single world from rest-free velocities (vel = cmd)."""
    pose = np.array(pose, float).reshape(1, -1, 3)
    R = pose.shape[1]
    cmd = np.array(cmd, float).reshape(1, R, 2)
    vel = cmd.copy()  # already at the commanded speed: no acceleration limit in the way
    slip = np.zeros((1, R, 2)) if slip is None else np.asarray(slip, float).reshape(1, R, 2)
    contact = np.zeros((1, R), bool)
    kernels.move(
        pose,
        vel,
        np.zeros((1, R, 2)),
        cmd,
        slip,
        np.array(limits, float),
        np.array([0.01, 0.01]),
        dt,
        np.zeros((1, 0, 3)),
        np.asarray(segments, float),
        0.3,
        6,
        contact,
    )
    return pose[0], contact[0]


def test_a_short_period_is_one_exact_arc_and_a_long_one_the_same_arc_in_sub_steps():
    start = np.array([[1.0, -2.0, 0.3], [4.0, 0.0, -2.0]])
    cmd = np.array([[0.6, 0.5], [-0.4, -0.7]])
    slip = np.array([[0.7, -1.2], [0.1, 0.4]])
    for dt in (0.1, 1.0):  # 0.06 m per period: one arc; 0.6 m: four sub-steps
        got, contact = move(start, cmd, dt, slip=slip)
        arc = unicycle_step(start, cmd[:, 0] + 0.01 * slip[:, 0], cmd[:, 1] + 0.01 * slip[:, 1], dt)
        if dt == 0.1:
            np.testing.assert_array_equal(got, arc)  # bit for bit: no sub-stepping
        else:
            np.testing.assert_allclose(got, arc, atol=1e-12)
        assert not contact.any()


def test_a_fast_robot_stops_at_the_wall_it_drives_into():
    wall = [[-10.0, 4.0, 10.0, 4.0]]  # y = 4, robot 2 m below it heading +y at 5 m/s
    got, contact = move(
        [[0.0, 2.0, np.pi / 2]], [[5.0, 0.0]], 1.0, segments=wall, limits=(5, 1, 50, 1)
    )
    assert got[0, 1] == pytest.approx(4.0 - 0.3, abs=1e-9)  # touching, on its own side
    assert contact[0]


def test_an_arc_rounding_a_wall_end_within_one_period_stops_before_its_chord_crosses():
    # a half turn of radius 0.6 around the end of the wall x = 0, y <= -1.3: the arc keeps
    # 0.4 m from the wall (no contact), but the chord between the two poses would cut it
    wall = np.array([[0.0, -5.0, 0.0, -1.3]])
    start = np.array([[-0.6, -1.5, np.pi / 2]])
    got, contact = move(start, [[0.6 * np.pi, -np.pi]], 1.0, segments=wall, limits=(5, 5, 50, 50))
    assert not path_crosses_wall(start[:, :2], got[:, :2], wall)[0]
    assert np.linalg.norm(got[0, :2] - start[0, :2]) > 0.5  # it got part of the way round
    assert contact[0]


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"dt": 1.0, "robot": RobotConfig(v_max=10.0)}, r"FormationConfig.dt: a robot can move"),
        ({"dt": 2.0, "robot": FAST}, r"= 10.08 m in one step, more than .* 9\.6 m"),
        ({"robot": RobotConfig(radius=0.001)}, r"raise robot.radius"),
        ({"dt": 1.0, "motion_noise": MotionNoise(v_std=3.0)}, r"motion_noise.v_std"),
    ],
)
def test_moves_beyond_the_sub_steps_are_rejected(overrides, match):
    with pytest.raises(ValueError, match=match):
        formation_env.FormationConfig(**overrides)


def test_every_dt_up_to_a_second_and_the_fast_configs_are_accepted():
    for dt in (0.1, 0.49, 0.5, 1.0):
        for kind in ROBOTS.values():
            formation_env.FormationConfig(dt=dt, **kind)


# ---------------------------------------------------------------- all-or-nothing reset
FLAKY_SPAWN = dict(scenario="obstacles", leader="random", n_followers=5, spawn_max_tries=1)


def first_seed(ok, cfg):
    """The first seed in 0..99 whose reset succeeds (ok) or fails (not ok)."""
    for seed in range(100):
        try:
            formation_env.parallel_env(**cfg).reset(seed=seed)
            worked = True
        except ValueError:
            worked = False
        if worked == ok:
            return seed
    raise AssertionError("no such seed")


def trace(env, steps, rng):
    out = []
    for _ in range(steps):
        obs, rew, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        out.append(np.concatenate([*obs.values(), list(rew.values())]))
    return np.array(out)


def test_a_failed_reset_leaves_the_env_exactly_as_it_was():
    cfg = dict(FLAKY_SPAWN, spawn_xy_std=1.5)
    good, bad = first_seed(True, cfg), first_seed(False, cfg)
    a, b = formation_env.parallel_env(**cfg), formation_env.parallel_env(**cfg)
    a.reset(seed=good)
    b.reset(seed=good)
    trace(a, 5, np.random.default_rng(0))
    trace(b, 5, np.random.default_rng(0))
    circles, pose = a.sim.circles.copy(), a.sim.pose.copy()
    with pytest.raises(ValueError, match=r"could not place follower_\d"):
        a.reset(seed=bad)  # the circles are drawn anew before the spawn fails
    np.testing.assert_array_equal(a.sim.circles, circles)
    np.testing.assert_array_equal(a.sim.pose, pose)
    # the episode goes on exactly as in the env that never saw the failed reset
    np.testing.assert_array_equal(
        trace(a, 40, np.random.default_rng(1)), trace(b, 40, np.random.default_rng(1))
    )
    # and the next unseeded reset continues the same seed stream
    np.testing.assert_array_equal(a.reset()[0]["follower_0"], b.reset()[0]["follower_0"])


def test_a_failed_first_reset_leaves_the_env_unsteppable():
    cfg = dict(FLAKY_SPAWN, spawn_xy_std=1.5)
    env = formation_env.parallel_env(**cfg)
    with pytest.raises(ValueError, match=r"could not place"):
        env.reset(seed=first_seed(False, cfg))
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        env.step({a: np.zeros(2) for a in env.possible_agents})


def test_an_error_after_the_simulator_reset_is_undone_too(monkeypatch):
    env = formation_env.parallel_env(n_followers=2)
    env.reset(seed=0)
    env.step({a: np.full(2, 0.5) for a in env.agents})
    pose, count = env.sim.pose.copy(), env.sim.step_count.copy()

    def broken(obs):
        raise RuntimeError("expert failed")

    monkeypatch.setattr(env, "_infos", broken)
    with pytest.raises(RuntimeError, match="expert failed"):
        env.reset(seed=5)
    np.testing.assert_array_equal(env.sim.pose, pose)
    np.testing.assert_array_equal(env.sim.step_count, count)
    assert env.agents == env.possible_agents  # still the old episode, still steppable


class StatefulLeader:
    """A leader plugin with per-episode state whose reset fails on demand."""

    fail = False

    def __init__(self, context):
        self.context, self.resets = context, 0

    def reset(self, ids):
        self.resets += 1
        if StatefulLeader.fail:
            raise RuntimeError("no path")

    def __call__(self, state, t):
        return 0.1, 0.0


@pytest.fixture
def stateful_leader(monkeypatch):
    from formation_env import registry

    monkeypatch.setitem(registry.LEADERS.factories, "stateful", StatefulLeader)
    monkeypatch.setattr(StatefulLeader, "fail", False)
    return StatefulLeader


def test_a_failed_leader_plugin_reset_restores_the_plugin(stateful_leader):
    env = formation_env.parallel_env(leader="stateful", n_followers=1)
    env.reset(seed=0)
    policy = env.sim.driver.policy
    stateful_leader.fail = True
    with pytest.raises(RuntimeError, match="no path"):
        env.reset(seed=1)
    assert env.sim.driver.policy.resets == 1  # the state before the failed reset
    assert env.sim.driver.policy is not policy  # the copy taken before the reset
    assert env.sim.driver.policy.context.config == env.sim.config
    assert policy.resets == 2


def test_a_failed_unseeded_reset_does_not_advance_the_seed_stream(stateful_leader):
    a = formation_env.parallel_env(leader="stateful", n_followers=2)
    b = formation_env.parallel_env(leader="stateful", n_followers=2)
    a.reset(seed=3)
    b.reset(seed=3)
    stateful_leader.fail = True
    with pytest.raises(RuntimeError, match="no path"):
        a.reset()  # spawns the next episode seed, then fails
    stateful_leader.fail = False
    for _ in range(2):
        np.testing.assert_array_equal(a.reset()[0]["follower_1"], b.reset()[0]["follower_1"])


def test_a_failed_vector_auto_reset_leaves_no_world_past_max_cycles(stateful_leader):
    venv = formation_env.vector_env(3, leader="stateful", n_followers=1, max_cycles=3)
    venv.reset(seed=0)
    zeros = np.zeros((3, 1, 2))
    venv.step(zeros)
    venv.step(zeros)
    stateful_leader.fail = True
    with pytest.raises(RuntimeError, match="no path"):
        venv.step(zeros)  # the episodes end, the auto-reset fails
    assert venv.sim.step_count.max() == 3
    with pytest.raises(
        RuntimeError, match=r"auto-reset of world\(s\) \[0, 1, 2\] failed.*call reset"
    ):
        venv.step(zeros)
    assert venv.sim.step_count.max() == 3
    stateful_leader.fail = False
    venv.reset(seed=0)
    venv.step(zeros)
    assert np.all(venv.sim.step_count == 1)


# ---------------------------------------------------------------- spawn along the route
def test_a_formation_too_deep_for_the_start_starts_further_along_the_route():
    env = formation_env.parallel_env(scenario="office", formation="diamond", n_followers=8)
    env.reset(seed=0)
    start, route = env.sim.world.start, env.sim.world.route
    leader = env.sim.pose[0, 0]
    assert leader[0] > start[0] and leader[1] == start[1] and leader[0] < route[0, 0]  # first leg
    assert leader[2] == 0.0  # heading along the leg
    assert penetration(env.sim) <= 0.0
    d = np.linalg.norm(env.sim.pose[0, 1:, :2] - env.sim.pose[0, 0, :2], axis=-1)
    assert np.all(np.abs(d - env.sim.slots[:, 0]) < 1.5)  # each follower near its slot
    first = env.sim.pose.copy()
    env.reset(seed=0)
    np.testing.assert_array_equal(env.sim.pose, first)  # still a function of the seed


def test_the_route_leader_heads_for_the_next_waypoint_from_a_moved_start():
    # 14 followers: the start moves 1.5 m past the route's first waypoint (8, 7)
    env = formation_env.parallel_env(
        scenario="office", formation="diamond", n_followers=14, leader="route"
    )
    env.reset(seed=0)
    x = [env.sim.pose[0, 0, 0]]
    assert x[0] > env.sim.world.route[0, 0] + 1.0
    for _ in range(30):
        env.step({a: np.zeros(2) for a in env.agents})
        x.append(env.sim.pose[0, 0, 0])
    assert np.all(np.diff(x) >= 0.0) and x[-1] > x[0] + 0.3  # onward, never back


def test_a_formation_that_fits_at_the_start_starts_there():
    env = formation_env.parallel_env(scenario="office", formation="wedge", n_followers=5)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.sim.pose[0, 0], env.sim.world.start)


def test_no_follower_starts_cut_off_from_its_leader():
    """The office's default team (wedge, 5 followers): the fifth slot lies through the
    wall in the room above on some seeds; such a follower starts at its feasible slot
    instead, in sight of its leader and in its room (it once started in the next room
    and its reference waited there for good)."""
    env = formation_env.vector_env(8, scenario="office")
    env.reset(seed=0)
    sim = env.sim
    rooms = np.array(list(sim.world.rooms.values()))
    lead = sim.pose[:, sim.leader_index, :2]  # (B, N, 2)
    fol = sim.pose[:, 1:, :2]
    crosses = path_crosses_wall(lead.reshape(-1, 2), fol.reshape(-1, 2), sim.segments)
    assert not crosses.any()

    def room(xy):
        inside = (rooms[:, 0] < xy[..., :1]) & (xy[..., :1] < rooms[:, 1])
        inside &= (rooms[:, 2] < xy[..., 1:]) & (xy[..., 1:] < rooms[:, 3])
        return np.argmax(inside, axis=-1)

    np.testing.assert_array_equal(room(fol), room(lead))
    assert penetration(sim) <= 0.0


def test_a_formation_that_fits_nowhere_still_raises():
    with pytest.raises(
        ValueError, match=r"does not fit the map's start area or anywhere along its route"
    ):
        formation_env.parallel_env(scenario="corridor", formation="line", n_followers=5).reset(
            seed=0
        )


# ---------------------------------------------------------------- the channel
def test_the_channel_delays_each_leader_of_a_hierarchy():
    delay = 7
    env = delayed_channel_env(delay, formation="column", n_followers=3, leader_ids=[0, 1, 1])
    assert env.sim._hist.shape[1:3] == (delay + 1, 2)  # leaders 0 and 1 only
    rng = np.random.default_rng(0)
    assert_sent_states_are_delayed(
        env, delay, 25, lambda agents: {a: rng.uniform(-1, 1, 2) for a in agents}
    )


def test_the_channel_step_cost_does_not_grow_with_the_delay():
    import time

    envs = {}
    for delay in (0, 1000):
        venv = formation_env.vector_env(
            64, leader_info="communicated", comm=CommConfig(delay=delay)
        )
        venv.reset(seed=0)
        envs[delay] = venv
    acts = np.zeros((64, envs[0].num_agents, 2))
    best = {0: np.inf, 1000: np.inf}
    for _ in range(5):  # interleaved, best of five: robust to a busy machine
        for delay, venv in envs.items():
            t0 = time.perf_counter()
            for _ in range(20):
                venv.step(acts)
            best[delay] = min(best[delay], time.perf_counter() - t0)
    assert best[1000] < 2.0 * best[0]  # a full-history copy per step is ~10x slower


def test_an_absurd_delay_is_rejected_not_allocated():
    with pytest.raises(
        ValueError, match=r"CommConfig.delay must be <= 1000 \[steps\], got 100000000"
    ):
        CommConfig(delay=10**8)
