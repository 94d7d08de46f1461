"""Sonar ray casting and the leader measurement against hand-computed geometry."""

import numpy as np
import pytest

import formation_env
from formation_env import kernels
from formation_env.robot import P3AT_SONARS

SONARS = P3AT_SONARS


def cast(pose, circles=np.zeros((0, 3)), segments=np.zeros((0, 4)), rays=3, width=np.radians(15)):
    pose = np.asarray(pose, float).reshape(1, -1, 3)
    ray_xy, ray_angle = kernels.sonar_rays(SONARS, width, rays)
    out = np.zeros((1, pose.shape[1], 16))
    kernels.cast_sonar(
        pose,
        ray_xy,
        ray_angle,
        rays,
        np.asarray(circles, float).reshape(1, -1, 3),
        np.asarray(segments, float).reshape(-1, 4),
        0.3,
        7.0,
        out,
    )
    return out[0]


def test_sonar_against_a_wall_at_known_distance():
    wall = [[2.0, -10.0, 2.0, 10.0]]  # x = 2, robot at origin facing +x
    r = cast([[0.0, 0.0, 0.0]], segments=wall, rays=1)[0]
    # sonars 3 and 4 point ±10° from x 0.245 m: range (2 − 0.245) / cos 10°
    assert r[3] == pytest.approx((2 - 0.245) / np.cos(np.radians(10)), abs=1e-9)
    assert r[4] == pytest.approx(r[3], abs=1e-9)
    assert r[0] == 7.0 and r[7] == 7.0  # side sonars parallel to the wall: no echo
    assert np.all(r[8:] == 7.0)  # rear sonars see nothing


def test_cone_reads_its_nearest_ray():
    wall = [[2.0, -10.0, 2.0, 10.0]]
    r1 = cast([[0.0, 0.0, 0.0]], segments=wall, rays=1)[0]
    r3 = cast([[0.0, 0.0, 0.0]], segments=wall, rays=3)[0]
    assert np.all(r3 <= r1 + 1e-12)
    # sonar 3 at +10°: its inner ray at 2.5° is nearest
    assert r3[3] == pytest.approx((2 - 0.245 - 0.027 * 0) / np.cos(np.radians(2.5)) + 0.0, rel=2e-2)


def test_max_range_and_culling():
    far = cast([[0.0, 0.0, 0.0]], circles=[[7.6, 0.0, 0.3]])[0]
    assert np.all(far == 7.0)
    near = cast([[0.0, 0.0, 0.0]], circles=[[3.0, 0.0, 1.0]], rays=1)[0]
    assert near[3] < 7.0 and near[3] == pytest.approx(near[4])


def test_robots_occlude_each_other():
    # robot 1 at 2 m ahead hides a wall at 5 m from robot 0
    wall = [[5.0, -10.0, 5.0, 10.0]]
    r = cast([[0.0, 0.0, 0.0], [2.0, 0.3, 0.0]], segments=wall, rays=1)
    assert r[0, 3] < 2.0 - 0.3  # hits robot 1's disc before the wall
    assert r[1, 3] == pytest.approx((5 - 2 - 0.245) / np.cos(np.radians(10)), abs=1e-9)


def test_circle_hit_distance_is_exact():
    r = cast([[0.0, 0.0, 0.0]], circles=[[3.0, 0.0, 1.0]], rays=1, width=0.0)[0]
    # ray from (0.245, 0.027) at 10°: solve |o + t u − c| = 0.5
    o, a = np.array([0.245, 0.027]), np.radians(10.0)
    u = np.array([np.cos(a), np.sin(a)])
    f = o - np.array([3.0, 0.0])
    b, c = f @ u, f @ f - 1.0
    assert r[3] == pytest.approx(-b - np.sqrt(b * b - c), abs=1e-9)


def test_leader_hidden_by_a_wall_is_not_visible():
    env = formation_env.parallel_env(
        scenario="office",
        formation="line",
        n_followers=2,
        sensor_noise=False,
        motion_noise=False,
        spawn_xy_std=0.0,
    )
    env.reset(seed=0)
    sim = env.sim
    # put follower_0 in the room above, behind the wall at y = 10, leader in the hallway
    sim.pose[0, 0] = (9.0, 8.0, 0.0)
    sim.pose[0, 1] = (9.0, 12.0, 0.0)
    sim.pose[0, 2] = (9.0, 6.0, 0.0)
    sim._sense(np.arange(1), np.zeros((1, sim._noise_buf.shape[-1])))
    obs = sim.observations()[0]
    L = env.obs_layout
    assert obs[0, L["leader_visible"]][0] == 0.0
    np.testing.assert_array_equal(obs[0, L["leader_measurement"]], 0.0)
    assert obs[1, L["leader_visible"]][0] == 1.0
    np.testing.assert_allclose(obs[1, L["leader_measurement"]], [2.0, np.pi / 2, 0.0], atol=1e-6)
    assert not sim.truth()["leader_visible"][0, 0] and sim.truth()["leader_visible"][0, 1]


def test_leader_beyond_range_is_not_visible():
    env = formation_env.parallel_env(
        formation=[(7.5, np.pi)], sensor_noise=False, motion_noise=False, spawn_xy_std=0.0
    )
    obs, infos = env.reset(seed=0)
    assert obs["follower_0"][env.obs_layout["leader_visible"]][0] == 0.0
    assert infos["follower_0"]["leader_visible"] is False


def test_noise_free_measurement_matches_truth():
    env = formation_env.parallel_env(sensor_noise=False, motion_noise=False)
    obs, infos = env.reset(seed=3)
    L = env.obs_layout
    for a in env.agents:
        lx, ly, lt = infos[a]["leader_state"][:3]
        x, y, t = infos[a]["pose"]
        m = obs[a][L["leader_measurement"]]
        assert m[0] == pytest.approx(np.hypot(lx - x, ly - y), abs=1e-5)
        assert np.cos(m[1] - (np.arctan2(ly - y, lx - x) - t)) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(obs[a][L["pose"]], [x, y, t], atol=1e-5)


def brute_force_sonar(pose, circles, segments, rays=3, width=np.radians(15), radius=0.3, rmax=7.0):
    """Every ray against every shape, in plain numpy: the oracle of the culled kernel."""
    ray_xy, ray_angle = kernels.sonar_rays(SONARS, width, rays)
    out = np.full((len(pose), 16), rmax)
    for i, (x, y, th) in enumerate(pose):
        c, s = np.cos(th), np.sin(th)
        o = np.array([x, y]) + ray_xy @ np.array([[c, s], [-s, c]])
        u = np.stack([np.cos(th + ray_angle), np.sin(th + ray_angle)], -1)
        discs = [tuple(cc) for cc in circles] + [
            (*pose[j, :2], radius) for j in range(len(pose)) if j != i
        ]
        best = np.full(len(o), rmax)
        for cx, cy, r in discs:
            f = o - [cx, cy]
            b = np.sum(f * u, 1)
            cc = np.sum(f * f, 1) - r * r
            disc = b * b - cc
            t = np.where(
                cc <= 0,
                0.0,
                np.where((b <= 0) & (disc >= 0), -b - np.sqrt(np.maximum(disc, 0)), np.inf),
            )
            best = np.minimum(best, t)
        for x1, y1, x2, y2 in segments:
            e = np.array([x2 - x1, y2 - y1])
            den = u[:, 0] * e[1] - u[:, 1] * e[0]
            w = np.array([x1, y1]) - o
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (w[:, 0] * e[1] - w[:, 1] * e[0]) / den
                sg = (w[:, 0] * u[:, 1] - w[:, 1] * u[:, 0]) / den
            ok = (np.abs(den) >= 1e-12) & (t >= 0) & (sg >= 0) & (sg <= 1)
            best = np.minimum(best, np.where(ok, t, np.inf))
        out[i] = best.reshape(16, rays).min(1)
    return out


@pytest.mark.parametrize("seed", range(8))
def test_culled_kernel_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    pose = np.column_stack([rng.uniform(-4, 4, (6, 2)), rng.uniform(-np.pi, np.pi, 6)])
    circles = np.column_stack([rng.uniform(-6, 6, (10, 2)), rng.uniform(0.1, 0.8, 10)])
    ends = rng.uniform(-8, 8, (12, 4))
    got = cast(pose, circles=circles, segments=ends)
    np.testing.assert_allclose(got, brute_force_sonar(pose, circles, ends), atol=1e-9)


@pytest.mark.parametrize("degrees", [200, 300, 320, 340, 359, 360])
def test_wide_cones_equal_brute_force(degrees):
    width = np.radians(degrees)
    for seed in range(6):
        rng = np.random.default_rng(seed)
        pose = np.column_stack([rng.uniform(-4, 4, (6, 2)), rng.uniform(-np.pi, np.pi, 6)])
        circles = np.column_stack([rng.uniform(-6, 6, (10, 2)), rng.uniform(0.1, 0.8, 10)])
        ends = rng.uniform(-8, 8, (12, 4))
        for rays in (2, 5):
            got = cast(pose, circles=circles, segments=ends, rays=rays, width=width)
            want = brute_force_sonar(pose, circles, ends, rays=rays, width=width)
            np.testing.assert_allclose(got, want, atol=1e-9)


def test_a_cone_wider_than_a_full_turn_is_rejected():
    with pytest.raises(ValueError, match=r"SonarConfig.cone_width must be <= 2π"):
        formation_env.SonarConfig(cone_width=2 * np.pi + 1e-9)
    formation_env.SonarConfig(cone_width=2 * np.pi)
