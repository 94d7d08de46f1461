"""Events from synthetic sonar readings; geometry fits; the Voronoi planner."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from controllers.navigation.perception import (
    PerceptionConfig,
    Wall,
    fit_circle,
    mates_in_way,
    perceive_obstacle,
    perceive_wall,
    robot_echoes,
    track_wall,
)
from controllers.navigation.planner import (
    PlannerConfig,
    VoronoiPlanner,
    clearance,
    plan_path,
    world_walls,
)
from formation_env.robot import P3AT_SONARS
from formation_env.world import load_map

CFG = PerceptionConfig()


def _ranges_to(pose, circles=(), walls=()):
    """Exact central-ray sonar ranges against circles and segments (synthetic readings)."""
    out = np.full(16, 7.0)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    for i, (mx, my, h) in enumerate(P3AT_SONARS):
        o = pose[:2] + np.array([c * mx - s * my, s * mx + c * my])
        d = np.array([np.cos(pose[2] + h), np.sin(pose[2] + h)])
        for cx, cy, r in circles:
            f = o - (cx, cy)
            b = f @ d
            disc = b * b - (f @ f - r * r)
            if disc >= 0 and -b - np.sqrt(disc) > 0:
                out[i] = min(out[i], -b - np.sqrt(disc))
        for x1, y1, x2, y2 in walls:
            e = np.array([x2 - x1, y2 - y1])
            m = np.array([[d[0], -e[0]], [d[1], -e[1]]])
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            t, u = np.linalg.solve(m, np.array([x1, y1]) - o)
            if t > 0 and 0 <= u <= 1:
                out[i] = min(out[i], t)
    return out


def test_obstacle_ahead_fires_and_far_one_does_not():
    pose = np.array([0.0, 0.0, 0.0])
    near = _ranges_to(pose, circles=[(1.2, 0.0, 0.4)])
    ob = perceive_obstacle(pose, near, CFG, CFG.obstacle_range)
    assert ob is not None
    # the assumed circle is on the right body and not smaller than it
    assert np.linalg.norm(ob.centre - [1.2, 0.0]) < ob.radius and ob.radius >= 0.4
    far = _ranges_to(pose, circles=[(3.0, 0.0, 0.4)])
    assert perceive_obstacle(pose, far, CFG, CFG.obstacle_range) is None
    # the same obstacle behind the robot fires only when it drives backward
    behind = _ranges_to(pose, circles=[(-1.2, 0.0, 0.4)])
    assert perceive_obstacle(pose, behind, CFG, CFG.obstacle_range) is None
    assert perceive_obstacle(pose, behind, CFG, CFG.obstacle_range, travel=-1.0) is not None
    # echoes marked as a team mate's are not an obstacle
    skip = near < 6.9
    assert perceive_obstacle(pose, near, CFG, CFG.obstacle_range, skip=skip) is None


def test_wall_alongside_fires_on_the_right_side():
    pose = np.array([0.0, 0.0, 0.1])
    r = _ranges_to(pose, walls=[(-5.0, 0.7, 5.0, 0.7)])
    wall = perceive_wall(pose, r, CFG, CFG.wall_range)
    assert wall is not None and wall.side == 1
    assert abs(wall.distance - 0.7) < 0.03
    assert abs(abs(wall.direction[0]) - 1.0) < 1e-3
    r = _ranges_to(pose, walls=[(-5.0, -0.7, 5.0, -0.7)])
    assert perceive_wall(pose, r, CFG, CFG.wall_range).side == -1
    r = _ranges_to(pose, walls=[(-5.0, 2.0, 5.0, 2.0)])
    assert perceive_wall(pose, r, CFG, CFG.wall_range) is None


def test_map_aided_obstacle_is_exact():
    pose = np.array([0.0, 0.0, 0.0])
    circles = np.array([[1.2, 0.1, 0.4]])
    r = _ranges_to(pose, circles=circles)
    cfg = PerceptionConfig(geometry="map")
    ob = perceive_obstacle(
        pose, r, cfg, cfg.obstacle_range, circles=circles, segments=np.zeros((0, 4))
    )
    assert ob.kind == "circle" and np.allclose(ob.centre, [1.2, 0.1]) and ob.radius == 0.4


def test_fit_circle_exact_points():
    a = np.linspace(0, 1.0, 5)
    c, r, rms = fit_circle(np.stack([2 + 0.5 * np.cos(a), -1 + 0.5 * np.sin(a)], -1))
    np.testing.assert_allclose(c, [2, -1], atol=1e-9)
    assert abs(r - 0.5) < 1e-9 and rms < 1e-9


def test_perception_config_rejects_bad_values():
    with pytest.raises(ValueError, match="geometry"):
        PerceptionConfig(geometry="lidar")
    with pytest.raises(ValueError, match="obstacle_range"):
        PerceptionConfig(obstacle_range=-1.0)


def test_office_path_keeps_clearance():
    world = load_map("office")
    cfg = PlannerConfig()
    wps = plan_path(world, world.start, world.goal, config=cfg)
    assert np.allclose(wps[-1], world.goal)
    pts = np.concatenate([world.start[None, :2], wps])
    line = np.concatenate([np.linspace(a, b, 50) for a, b in itertools.pairwise(pts)])
    assert clearance(line, world_walls(world), world.circles).min() >= cfg.clearance - 1e-9


def test_unreachable_goal_raises():
    box = np.array(
        [[0, 0, 10, 0], [10, 0, 10, 10], [10, 10, 0, 10], [0, 10, 0, 0], [5, 0, 5, 10]], dtype=float
    )  # a wall splits the box in two
    planner = VoronoiPlanner(box, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="no path"):
        planner.plan([2.0, 5.0], [8.0, 5.0])
    with pytest.raises(ValueError, match="closer than"):
        planner.plan([2.0, 5.0], [5.1, 5.0])
    assert len(planner.plan([2.0, 2.0], [2.0, 8.0])) >= 1


def test_track_wall_converges_onto_the_refitted_line_and_keeps_its_place():
    """A wall memory fitted 5° off is pulled onto the wall seen each step (O2 states)."""
    err = np.radians(5.0)
    point, direction = np.array([2.0, 3.9]), np.array([np.cos(err), -np.sin(err)])
    seen = Wall(np.array([2.5, 4.0]), np.array([-1.0, 0.0]), 1, 0.6)  # y = 4, sign flipped
    for _ in range(40):  # bounded
        point, direction = track_wall(point, direction, seen.point, seen.direction, 0.8)
    np.testing.assert_allclose(direction, [1.0, 0.0], atol=1e-3)  # the memory's sign kept
    np.testing.assert_allclose(point, [2.0, 4.0], atol=1e-2)  # projected, not moved along


def test_a_crossing_mate_counts_where_it_would_stop():
    """Followers 0 and 1: 1 drives at 0.4 m/s across 0's way (0 faces +x, 1 faces +y)."""
    pose = np.array([[[0.0, 0.0, 0.0], [2.0, -1.0, np.pi / 2]]])
    vel = np.array([[[0.3, 0.0], [0.4, 0.0]]])
    ranges = np.full((1, 2, 16), 7.0)
    leader = np.zeros((1, 2, 3))
    known = np.zeros((1, 2), bool)
    a_max, dt, R = 0.3, 0.1, 0.3
    args = (pose, ranges, 7.0, leader, np.zeros((1, 2, 2)), known, pose, vel, R, 0.3, 0.25)
    _, (pts, _, valid, credit) = robot_echoes(*args, a_max, dt)
    ring = slice(16 + 16 * 2, 16 + 16 * 2 + 8)  # follower 0's view of mate 1: now
    stop = slice(ring.stop, ring.stop + 8)  # ... and where it stops
    assert valid[0, 0, ring].all() and valid[0, 0, stop].all()
    shift = 0.4**2 / (2 * a_max) + 0.4 * dt  # its braking distance, along +y
    np.testing.assert_allclose(pts[0, 0, stop] - pts[0, 0, ring], [[0.0, shift]] * 8, atol=1e-12)
    np.testing.assert_allclose(credit[0, 0, stop], 0.0, atol=1e-12)  # crossing: no receding
    # follower 1 sees mate 0 drive along +x: across its way too, the whole shift counts
    ring0 = slice(16 + 16, 16 + 16 + 8)
    stop0 = slice(ring0.stop, ring0.stop + 8)
    shift0 = 0.3**2 / (2 * a_max) + 0.3 * dt
    np.testing.assert_allclose(pts[0, 1, stop0] - pts[0, 1, ring0], [[shift0, 0.0]] * 8, atol=1e-12)
    # a mate driving away ahead (the same heading) is credited, not shifted
    pose_ahead = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    args = (pose_ahead, ranges, 7.0, leader, np.zeros((1, 2, 2)), known, pose_ahead, vel, R)
    _, (pts, _, valid, credit) = robot_echoes(*args, 0.3, 0.25, a_max, dt)
    assert not valid[0, 0, stop].any()
    np.testing.assert_allclose(credit[0, 0, ring], 0.4)
    # without a braking model there are no stopping outlines
    _, (_, _, valid, _) = robot_echoes(*args, 0.3, 0.25)
    assert not valid[0, 0, stop].any()


def test_a_mate_is_in_the_way_only_ahead_on_the_path_close_and_closing():
    """Follower 0 at the origin drives to (3, 0); mates 1-3 are tried one change at a
    time from a mate 0.7 m ahead on the path coming toward it at 0.3 m/s."""
    reach, diameter, gap = 0.64, 0.54, 0.35

    def mate(x, y, heading, v, v0=0.0):
        pose = np.array([[[0.0, 0.0, 0.0], [x, y, heading]]])
        vel = np.array([[[v0, 0.0], [v, 0.0]]])
        target = np.array([[[3.0, 0.0], [x, y]]])
        return mates_in_way(pose, target, pose, vel, reach, diameter, gap)[0, 0]

    assert mate(0.7, 0.0, np.pi, 0.3) == 1  # ahead, on the path, close, coming
    assert mate(-0.6, 0.0, 0.0, 0.3) == -1  # behind (on the path: within reach of its start)
    assert mate(0.7, 0.7, np.pi, 0.3) == -1  # off the path
    assert mate(1.5, 0.0, np.pi, 0.3) == -1  # farther than the gap
    assert mate(0.7, 0.0, 0.0, 0.3) == -1  # driving away
    assert mate(0.7, 0.0, 0.0, 0.0, v0=0.3) == 1  # standing while follower 0 drives on
    # the nearest of two in the way; on a tie, the lower index
    pose = np.array([[[0.0, 0.0, 0.0], [0.8, 0.0, np.pi], [0.7, 0.05, np.pi], [0.7, 0.05, np.pi]]])
    vel = np.zeros((1, 4, 2))
    vel[0, 1:, 0] = 0.3
    target = np.concatenate([[[[3.0, 0.0]]], pose[:, 1:, :2]], 1)
    assert mates_in_way(pose, target, pose, vel, reach, diameter, gap)[0, 0] == 2
