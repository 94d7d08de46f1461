"""The braking-distance speed governor and its echo memory (controllers.navigation.safety)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.navigation.safety import EchoMemory, Governor, echoes, free_travel, govern_speed
from formation_env.vector import FormationVectorEnv

R, A_MAX, DT = 0.3, 0.3, 0.1


def _sensed(env: FormationVectorEnv, poses: np.ndarray) -> np.ndarray:
    """Noise-free sonar ranges of robot 1 placed at each world's pose (robot 0 parked)."""
    sim = env.sim
    sim.pose[:, 0] = [1.0, 3.5, 0.0]
    sim.pose[:, 1] = poses
    sim._sense(np.arange(sim.B), sim._take_noise(np.arange(sim.B)))
    return sim.sonar[:, 1].copy()


@pytest.fixture(scope="module")
def corridor() -> FormationVectorEnv:
    env = FormationVectorEnv(
        3, scenario="corridor", n_followers=1, sensor_noise=False, motion_noise=False
    )
    env.reset(seed=0)
    return env


def test_free_travel_to_a_wall_ahead_and_astern(corridor):
    # the corridor's end wall is x = 30; robots on its axis y = 2, facing it or away
    poses = np.array([[29.0, 2.0, 0.0], [28.0, 2.0, 0.0], [29.0, 2.0, np.pi]])
    ranges = _sensed(corridor, poses)
    ahead, astern = free_travel(*echoes(ranges, 7.0, 0.15), R, gap=0.05)
    want = 30.0 - poses[:, 0] - R - 0.05
    np.testing.assert_allclose(ahead[:2], want[:2], atol=0.02)
    np.testing.assert_allclose(astern[2], want[2], atol=0.02)


def test_wall_alongside_does_not_slow_a_robot_driving_along_it(corridor):
    # the side wall y = 0 is 0.6 m from the centre, outside the swept band
    local = echoes(_sensed(corridor, np.array([[10.0, 0.6, 0.0]] * 3)), 7.0, 0.15)
    gov = Governor(radius=R, a_max=A_MAX, dt=DT)
    v = govern_speed(np.full(3, 0.6), np.zeros(3), local, gov)
    np.testing.assert_array_equal(v, 0.6)
    # turning toward it at full rate while braking does
    w = np.full(3, -0.75)
    assert np.all(govern_speed(np.full(3, 0.6), w, local, gov) < 0.5)


def test_bound_stops_in_time_and_is_zero_at_contact():
    pts = np.array([[[1.0, 0.0]], [[R + 0.05, 0.0]]])  # echoes dead ahead
    local = (pts, np.zeros((2, 1)), np.ones((2, 1), bool))
    gov = Governor(radius=R, a_max=A_MAX, dt=DT)
    v = govern_speed(np.array([0.6, 0.6]), np.zeros(2), local, dataclasses.replace(gov, share=1.0))
    free = 1.0 - R - 0.05
    assert v[0] ** 2 / (2 * A_MAX) + v[0] * DT == pytest.approx(free)
    assert v[1] == 0.0
    # by default each robot claims half the gap: two governed robots meeting head-on
    half = govern_speed(0.6, 0.0, (pts[0], np.zeros(1), np.ones(1, bool)), gov)
    root = -A_MAX * DT + np.sqrt((A_MAX * DT) ** 2 + A_MAX * free)  # stops within free / 2
    assert half == pytest.approx(min(root, free / 2))  # the k·f bound (k = 1/s) binds here
    # reversing away from it is not limited
    back = govern_speed(-0.5, 0.0, (pts[1], np.zeros(1), np.ones(1, bool)), gov)
    assert back == -0.5


def test_min_range_reading_counts_as_echo_at_the_mount():
    ranges = np.full(16, 7.0)
    ranges[3] = 0.15  # the 10° front sonar saturates
    ahead, _ = free_travel(*echoes(ranges, 7.0, 0.15), R, gap=0.05)
    assert ahead == 0.0


def test_memory_keeps_an_echo_the_robot_turned_away_from():
    mem = EchoMemory((1,), steps=3, max_range=7.0, min_range=0.15)
    pose0 = np.array([[1.0, 2.0, 0.3]])
    ranges = np.full((1, 16), 7.0)
    ranges[0, 3] = 1.2
    mem.update(pose0, ranges)
    pts, unc, valid = mem.local(pose0)
    now, unc_now, _ = echoes(ranges, 7.0, 0.15)
    np.testing.assert_allclose(pts[0, valid[0]], now[0, 3:4], atol=1e-12)
    # turn in place so that no sonar sees it: the remembered echo stays where it was
    pose1 = pose0 + np.array([0.0, 0.0, 2.0])
    mem.update(pose1, np.full((1, 16), 7.0))
    pts1, _, valid1 = mem.local(pose1)
    c, s = np.cos(2.0), np.sin(2.0)
    x, y = now[0, 3]
    np.testing.assert_allclose(pts1[0, valid1[0]], [[c * x + s * y, -s * x + c * y]], atol=1e-12)
    mem.reset(0)
    assert not mem.local(pose1)[2].any()
    with pytest.raises(ValueError, match=r"EchoMemory\.steps"):
        EchoMemory((1,), steps=0, max_range=7.0, min_range=0.15)


def test_governed_reckless_driver_rarely_touches_the_office():
    """Full speed with random turns from random office starts, governed and not.

    Sixteen 15° cones leave blind slivers (a door jamb can slip between the 30° and 50°
    cones), so the governor is not a proof of safety: it must cut contacts to a rare few.
    """
    B, steps = 32, 300
    env = FormationVectorEnv(B, scenario="office", leader="stop", n_followers=1)
    env.reset(seed=3)
    sim = env.sim
    rng = np.random.default_rng(0)
    mem = EchoMemory((B,), 10, 7.0, sim.config.sonar.min_range)
    rob = sim.config.robot
    governor = Governor(radius=rob.radius, a_max=rob.a_max, dt=sim.config.dt)
    for _ in range(steps):  # bounded
        w = rng.uniform(-1.0, 1.0, B) * rob.w_max
        pose = sim.pose[:, 1]
        mem.update(pose, sim.sonar[:, 1])
        v = govern_speed(np.full(B, rob.v_max), w, mem.local(pose), governor)
        sim.step(np.stack([v / rob.v_max, w / rob.w_max], -1)[:, None])
    governed = int(sim.collisions[:, 1].sum())
    env.reset(seed=3)
    for _ in range(steps):  # bounded
        w = rng.uniform(-1.0, 1.0, B)
        sim.step(np.stack([np.ones(B), w], -1)[:, None])
    reckless = int(sim.collisions[:, 1].sum())
    assert governed <= 2
    assert reckless >= 20 * max(governed, 1)


@pytest.mark.parametrize("gain", [1.0, 1e6])
def test_governed_speed_is_the_stop_bound_of_the_free_travel(gain):
    # the compiled governor skips echoes too far to bound |v|; it must still clip v to
    # exactly the braking bound of the least free travel (numpy free_travel, no skipping)
    rng = np.random.default_rng(3)
    M, P, share = 600, 48, 0.5
    v = rng.uniform(-0.7, 0.7, M)
    v[::5] = 0.0
    w = rng.choice([0.0, 0.6, -1.2], M)
    for scale in (0.6, 2.0, 6.0):  # echoes near (bounds bind) to far (most skipped)
        pts = rng.uniform(-scale, scale, (M, P, 2))
        unc = rng.uniform(0.0, 0.1, (M, P))
        valid = rng.uniform(size=(M, P)) < 0.7
        gov = Governor(radius=R, a_max=A_MAX, dt=DT, gain=gain, share=share)
        got = govern_speed(v, w, (pts, unc, valid), gov)
        turn = np.clip(w * (np.abs(v) / A_MAX + DT), -np.pi / 2, np.pi / 2)
        ahead, astern = free_travel(pts, unc, valid, R, gap=0.05, turn=turn)

        def bound(free):
            f = share * free
            stop = -A_MAX * DT + np.sqrt((A_MAX * DT) ** 2 + 2 * A_MAX * f)
            return np.minimum(stop, gain * f)

        want = np.clip(v, -bound(astern), bound(ahead))
        assert np.mean(np.abs(want - v) > 1e-9) > (0.2 if scale < 1 else 0.0)  # bounds bind
        np.testing.assert_allclose(got, want, atol=1e-9)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("radius", 0.0, r"Governor\.radius must be finite and > 0, got 0\.0"),
        ("a_max", float("nan"), r"Governor\.a_max must be finite and > 0, got nan"),
        ("dt", -0.1, r"Governor\.dt must be finite and > 0"),
        ("share", 1.5, r"Governor\.share must be <= 1 \(a fraction\), got 1\.5"),
    ],
)
def test_governor_refuses_settings_that_would_divide_by_zero_or_overclaim(field, value, message):
    settings = {"radius": R, "a_max": A_MAX, "dt": DT, field: value}
    with pytest.raises(ValueError, match=message):
        Governor(**settings)
