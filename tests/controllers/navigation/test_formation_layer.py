"""The team layer's geometry: the via search and the boxed-in check of arrival poses."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.navigation.formation import (
    OPEN_MARGIN,
    REACH_MARGIN,
    TeamConfig,
    _clear_of,
    _passable,
    _via,
    slots_reachable,
)
from formation_env.geometry import _crosses, _to_segment

R = 0.3
# a corridor 1.2 m wide along x (walls at y = ±0.6), closed at x = -5 and x = 5
CORRIDOR = np.array(
    [[-5.0, -0.6, 5.0, -0.6], [-5.0, 0.6, 5.0, 0.6], [-5.0, -0.6, -5.0, 0.6], [5.0, -0.6, 5.0, 0.6]]
)
NO_CIRCLES = np.zeros((0, 3))


def test_a_follower_behind_an_earlier_slot_in_a_narrow_corridor_is_boxed_in():
    """Two followers at x = -3 and -4 whose slots are at x = 0 and x = 1, the leader at
    x = 3: whoever settles at x = 0 first walls the corridor off for the other."""
    team = np.array([[-3.0, 0.0], [-4.0, 0.0]])
    slots = np.array([[0.0, 0.0], [1.0, 0.0]])
    leader, heard = np.array([3.0, 0.0]), np.array([True, True])
    args = (leader, slots, CORRIDOR, NO_CIRCLES, R)
    assert not slots_reachable(team, heard, np.array([0, 1]), *args)  # x = 0 first: boxed
    assert slots_reachable(team, heard, np.array([1, 0]), *args)  # the deeper one first
    # a follower not heard is not checked
    assert slots_reachable(team, np.array([True, False]), np.array([0, 1]), *args)


def test_a_gap_a_few_centimetres_wider_than_the_body_is_not_a_way_to_a_slot():
    """A 0.76 m slot between two walls (0.08 m wider than the body's 0.6 m and its
    5 cm margins): open on the map, but not comfortably (REACH_MARGIN), so the leader
    does not choose an arrival pose that sends a follower through it."""
    slit = np.array([[-5.0, -0.38, 5.0, -0.38], [-5.0, 0.38, 5.0, 0.38]])
    team, slots = np.array([[-3.0, 0.0]]), np.array([[1.0, 0.0]])
    args = (np.array([True]), np.array([0]), np.array([3.0, 0.0]), slots, slit, NO_CIRCLES, R)
    assert slots_reachable(team, *args, margin=0.05)
    assert not slots_reachable(team, *args)
    assert REACH_MARGIN > 0.08  # the default is the comfortable one
    wide = slit * [1.0, 1.3, 1.0, 1.3]  # a 0.99 m slot is open either way
    assert slots_reachable(team, *args[:4], wide, NO_CIRCLES, R)


def test_a_follower_standing_in_a_mates_margin_is_not_locked_in_by_it():
    """A follower 0.6 m from a settled mate (inside the mate's margin plus its own
    clearance: no grid cell next to it is clear) can still move away from it to its
    slot."""
    team = np.array([[0.0, 0.0], [-2.0, 0.0]])
    slots = np.array([[-2.7, 0.0], [0.7, 3.0]])  # follower 0 settled; 1's slot is off
    open_map = np.array([[-9.0, -9.0, 9.0, -9.0], [-9.0, 9.0, 9.0, 9.0]])
    team[1] = slots[0] + [0.6, 0.0]  # follower 1 stands 0.6 m from follower 0's slot
    assert slots_reachable(
        team, np.array([True, True]), np.array([0, 1]), np.array([5.0, 5.0]), slots, open_map,
        NO_CIRCLES, R,
    )  # fmt: skip


def test_the_via_point_leads_round_a_corner_and_is_never_the_start_when_a_way_exists():
    """From inside an L-bend, the goal round the corner: the via point is on the way,
    seen straight from the start, and not the start itself."""
    walls = np.array(
        [[-3.0, -0.6, 0.6, -0.6], [0.6, -0.6, 0.6, 3.0], [-3.0, 0.6, -0.6, 0.6], [-0.6, 0.6, -0.6, 3.0],
         [-3.0, -0.6, -3.0, 0.6], [-0.6, 3.0, 0.6, 3.0]]
    )  # fmt: skip  (closed at both ends)
    q, goal = np.array([-2.0, 0.0]), np.array([0.0, 2.5])
    vx, vy, found = _via(q[0], q[1], goal[0], goal[1], q[0], q[1], walls, NO_CIRCLES, R)
    assert found
    assert np.hypot(vx - q[0], vy - q[1]) > 0.5  # it leads on, to the corner
    assert abs(vy) < 0.6 and vx > q[0]
    # a goal walled off: not found, the start returned
    shut = np.vstack([walls, [[-0.6, 1.0, 0.6, 1.0]]])
    vx, vy, found = _via(q[0], q[1], goal[0], goal[1], q[0], q[1], shut, NO_CIRCLES, R)
    assert not found and (vx, vy) == (q[0], q[1])


def test_a_via_point_from_a_start_too_near_an_obstacle_is_the_next_cell_on_the_way():
    """No straight line from the start clears a post 0.4 m off: the via point is the
    first cell of the way, not the start (which held the follower for good)."""
    post = np.array([[0.4, 0.0, 0.1]])
    open_map = np.array([[-9.0, -9.0, 9.0, -9.0], [-9.0, 9.0, 9.0, 9.0]])
    vx, vy, found = _via(0.0, 0.0, -3.0, 0.0, 0.0, 0.0, open_map, post, R)
    assert found and (vx, vy) != (0.0, 0.0)
    assert np.hypot(vx, vy) == pytest.approx(0.1, abs=0.05) and vx < 0.0


@pytest.mark.parametrize("field", ["leash", "ref_speed", "look_ahead"])
def test_team_config_names_a_bad_field(field):
    with pytest.raises(ValueError, match=f"TeamConfig.{field} must be finite and > 0, got -1"):
        TeamConfig(**{field: -1.0})


def _gap(ax, ay, bx, by, w):
    """Distance between the segment a-b and the wall w (0 where they cross)."""
    if _crosses(ax, ay, bx, by, *w):
        return 0.0
    return min(
        _to_segment(w[0], w[1], ax, ay, bx, by), _to_segment(w[2], w[3], ax, ay, bx, by),
        _to_segment(ax, ay, *w), _to_segment(bx, by, *w),
    )  # fmt: skip


def test_the_culled_clearance_and_straight_drive_tests_agree_with_the_full_ones():
    """The team layer skips walls and circles whose bounding boxes are out of reach
    before computing a distance; on random maps and queries that skipping changes no
    answer (the full tests: every wall and circle, as the layer once computed them)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(0, 10, (20, 2))
        segments = np.concatenate([a, a + rng.uniform(-3, 3, (20, 2))], axis=1)
        circles = np.concatenate([rng.uniform(0, 10, (8, 2)), rng.uniform(0.1, 0.8, (8, 1))], 1)
        for x, y, bx, by, body in rng.uniform([0, 0, 0, 0, 0.05], [10, 10, 10, 10, 1.0], (50, 5)):
            near = min(
                [_to_segment(x, y, *w) for w in segments]
                + [np.hypot(x - cx, y - cy) - cr for cx, cy, cr in circles]
            )
            assert _clear_of(x, y, segments, circles, body) == (near >= body)
            clear = body + OPEN_MARGIN
            full = all(_gap(x, y, bx, by, w) >= clear for w in segments) and all(
                _to_segment(cx, cy, x, y, bx, by) >= cr + clear for cx, cy, cr in circles
            )
            assert _passable(x, y, bx, by, segments, circles, body) == full


@pytest.mark.parametrize(("scenario", "seed", "sharp"), [("obstacles", 7, True), ("office", 0, False)])
def test_a_sharp_start_lays_the_trail_behind_the_way_the_leader_will_go(scenario, seed, sharp):
    """``obstacles`` starts the leader facing east with its plan going north: its trail
    (along which the rear slots are laid) starts straight back along the plan's way, not
    along the heading, where after the turn the rear-left slot lay ahead of the leader
    and its follower was pushed before it (seeds 7, 8). The office starts along its
    route: the trail starts straight back along the heading, as before."""
    from controllers import expert_policy
    from formation_env.vector import FormationVectorEnv

    env = FormationVectorEnv(1, scenario=scenario, leader="des")
    obs, _ = env.reset(seed=seed)
    env.step(expert_policy("des", env).act_batch(obs))  # the leader plans at its first step
    lead, trail = env.scripted_leader, env.scripted_leader.trail
    start = lead.home[0]
    wps = lead.waypoints[0, : lead.n_waypoints[0]]
    way = next(w for w in wps if np.linalg.norm(w - start) > 0.5) - start
    pts = trail.points[0, 1 : trail.count[0] - 1]  # the seeded line (index 0 may be new)
    back = pts.mean(axis=0) - start
    heading = env.sim.pose[0, 0, 2]  # barely turned after one step
    behind_way = np.dot(back, way) / (np.linalg.norm(back) * np.linalg.norm(way))
    behind_heading = np.dot(back, [np.cos(heading), np.sin(heading)]) / np.linalg.norm(back)
    assert behind_way < -0.99 if sharp else behind_heading < -0.99
    assert (abs(np.arctan2(way[1], way[0]) - heading) > np.pi / 4) == sharp
