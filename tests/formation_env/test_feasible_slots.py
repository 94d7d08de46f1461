"""Feasible slots: the rule of ``geometry.feasible_slots`` against walls, circles, bounds."""

from __future__ import annotations

import numpy as np
import pytest

from formation_env.geometry import (
    SLOT_MARGIN,
    SLOT_SPACING_MARGIN,
    _feasible_parallel,
    _feasible_serial,
    feasible_slots,
    slot_candidates,
)
from formation_env.world import load_map

R = 0.3  # robot radius [m]
CLEAR = R + SLOT_MARGIN
NO_CIRCLES = np.zeros((1, 0, 3))
WALL = np.array([[0.0, 10.0, 20.0, 10.0]])  # a long wall at y = 10


def one(leader, slot, segments=WALL, circles=NO_CIRCLES, bounds=None):
    xy, found = feasible_slots(
        np.array([[leader]], float), np.array([[slot]], float), segments, circles, bounds, R
    )
    return xy[0, 0], bool(found[0, 0])


def segment_distance(p, seg):
    a, b = seg[:2], seg[2:]
    u = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(p - (a + u * (b - a)))


def crosses(p, q, seg):
    a, b = seg[:2], seg[2:]

    def side(o, u, v):
        return np.sign((u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0]))

    return side(p, q, a) != side(p, q, b) and side(a, b, p) != side(a, b, q)


def test_a_free_slot_is_unchanged():
    office = load_map("office")
    leader, slot = np.array([8.0, 7.0]), np.array([7.0, 6.0])  # in the hallway
    xy, found = one(leader, slot, office.segments, office.circles[None], office.bounds)
    np.testing.assert_array_equal(xy, slot)
    assert found


def test_a_slot_inside_a_wall_moves_to_the_leaders_side():
    leader = np.array([5.0, 9.0])
    xy, found = one(leader, [6.0, 10.0])  # the slot sits on the wall
    assert found
    assert xy[1] <= 10.0 - CLEAR + 1e-9  # below the wall, with the clearance
    assert segment_distance(xy, WALL[0]) >= CLEAR - 1e-9
    assert not crosses(leader, xy, WALL[0])
    assert np.linalg.norm(xy - [6.0, 10.0]) < CLEAR + 0.1 + 1e-9  # the nearest ring


def test_a_slot_behind_a_wall_comes_back_into_the_leaders_room():
    leader = np.array([5.0, 9.2])
    xy, found = one(leader, [5.0, 10.3])  # in the room above, free but unreachable
    assert found and xy[1] < 10.0 - CLEAR + 1e-9
    assert not crosses(leader, xy, WALL[0])


def test_a_slot_inside_a_circle_moves_out_of_it():
    circle = np.array([[[3.0, 0.0, 0.5]]])
    xy, found = one([0.0, 0.0], [3.1, 0.0], np.zeros((0, 4)), circle)
    assert found
    assert np.linalg.norm(xy - [3.0, 0.0]) >= 0.5 + CLEAR - 1e-9
    np.testing.assert_allclose(xy, [3.9, 0.0], atol=1e-9)  # the nearest free point
    # at the centre every point of the ring is as near: the one nearest the leader wins
    xy, _ = one([0.0, 0.0], [3.0, 0.0], np.zeros((0, 4)), circle)
    assert np.linalg.norm(xy - [3.0, 0.0]) == pytest.approx(0.9)
    assert xy[0] < 2.11 and abs(xy[1]) < 0.06  # within one point spacing of (2.1, 0)


def test_bounds_and_leader_clearance():
    xy, _ = one([1.0, 1.0], [1.0, -0.5], np.zeros((0, 4)), bounds=(0.0, 10.0, 0.0, 10.0))
    assert xy[1] >= CLEAR - 1e-9
    xy, _ = one([0.0, 0.0], [0.3, 0.0], np.zeros((0, 4)))  # on top of the leader
    assert np.linalg.norm(xy) >= 2 * R + SLOT_MARGIN - 1e-9


def test_no_feasible_point_returns_the_nominal_slot_flagged():
    box = np.array(  # a 0.6 m box around the leader: nothing fits inside
        [
            [-0.3, -0.3, 0.3, -0.3],
            [0.3, -0.3, 0.3, 0.3],
            [0.3, 0.3, -0.3, 0.3],
            [-0.3, 0.3, -0.3, -0.3],
        ]
    )
    xy, found = one([0.0, 0.0], [1.0, 0.0], box)
    np.testing.assert_array_equal(xy, [1.0, 0.0])
    assert not found


def test_candidates_are_rings_of_step_spacing_up_to_3_m():
    offsets, start = slot_candidates()
    radius = np.linalg.norm(offsets, axis=1)
    assert len(start) == 31 and radius.max() == pytest.approx(3.0)
    for k in range(30):
        ring = offsets[start[k] : start[k + 1]]
        np.testing.assert_allclose(np.linalg.norm(ring, axis=1), 0.1 * (k + 1))
        gap = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1)
        assert gap.max() <= 0.1 + 1e-9


def reference(leader, slot, segments, circles, bounds, taken=(), doors=()):
    """The rule written plainly: every candidate of the nearest feasible ring, in numpy;
    ``taken``: the feasible slots of the followers before this one."""

    def free(p):  # p (M, 2)
        ok = np.linalg.norm(p - leader, axis=1) >= 2 * R + SLOT_MARGIN
        for q in taken:
            ok &= np.linalg.norm(p - q, axis=1) >= 2 * R + SLOT_SPACING_MARGIN - 1e-12
        for door in doors:
            middle, half = (door[:2] + door[2:]) / 2, np.hypot(*(door[2:] - door[:2])) / 2
            ok &= np.linalg.norm(p - middle, axis=1) >= half + CLEAR - 1e-12
        if bounds is not None:
            x0, x1, y0, y1 = bounds
            ok &= (x0 + CLEAR <= p[:, 0]) & (p[:, 0] <= x1 - CLEAR)
            ok &= (y0 + CLEAR <= p[:, 1]) & (p[:, 1] <= y1 - CLEAR)
        if len(circles):
            gap = np.linalg.norm(p[:, None] - circles[None, :, :2], axis=-1) - circles[:, 2]
            ok &= np.all(gap >= CLEAR, axis=1)
        for seg in segments:
            ok &= np.array([segment_distance(q, seg) >= CLEAR for q in p])
            ok &= np.array([not crosses(leader, q, seg) for q in p])
        return ok

    if free(slot[None])[0]:
        return slot, True
    offsets, start = slot_candidates()
    for k in range(len(start) - 1):
        cand = slot + offsets[start[k] : start[k + 1]]
        ok = free(cand)
        if ok.any():
            d = np.where(ok, np.linalg.norm(cand - leader, axis=1), np.inf)
            return cand[np.argmin(d)], True
    return slot, False


@pytest.mark.parametrize("separate", [False, True])
@pytest.mark.parametrize("kernel", [_feasible_serial, _feasible_parallel])
@pytest.mark.parametrize("scenario", ["office", "obstacles"])
def test_compiled_rule_matches_the_plain_one_on_random_worlds(
    kernel, scenario, separate, monkeypatch
):
    import formation_env.geometry as geometry

    monkeypatch.setattr(geometry, "_feasible_serial", kernel)
    monkeypatch.setattr(geometry, "_feasible_parallel", kernel)
    world = load_map(scenario)
    rng = np.random.default_rng(0)
    B, N = 10, 4
    x0, x1, y0, y1 = world.bounds
    leader = np.stack(
        [rng.uniform(x0 + 1, x1 - 1, (B, N)), rng.uniform(y0 + 1, y1 - 1, (B, N))], -1
    )
    nominal = leader + rng.normal(0.0, 2.0, (B, N, 2))
    circles = np.stack([world.sample_circles(rng) for _ in range(B)])
    if scenario == "obstacles":  # slots in and near the circles
        nominal[:, :2] = circles[:, :2, :2] + rng.normal(0.0, 0.3, (B, 2, 2))
    xy, found = feasible_slots(
        leader, nominal, world.segments, circles, world.bounds, R, separate=separate,
        doors=world.doors,
    )  # fmt: skip
    moved = 0
    for b in range(B):
        for k in range(N):
            taken = xy[b, :k] if separate else ()
            want, ok = reference(
                leader[b, k], nominal[b, k], world.segments, circles[b], world.bounds, taken,
                world.doors,
            )  # fmt: skip
            np.testing.assert_allclose(xy[b, k], want, atol=1e-12)
            assert found[b, k] == ok
            moved += not np.array_equal(want, nominal[b, k])
    assert moved >= 10  # the draw exercises the search, not only free slots


def test_a_wall_clear_of_the_line_to_the_nominal_slot_still_blocks_a_candidate():
    """The wall does not cut leader -> nominal slot, but cuts leader -> the best point of
    the ring (2.317, 0.203); the slot goes to the next best point, in the leader's view."""
    circles = np.array([[[1.892, -0.564, 0.471], [2.97, 0.899, 0.173]]])
    wall = np.array([[1.899, 1.133, 1.903, 0.086]])
    nominal = np.array([2.026, -0.434])
    xy, found = one([0.0, 0.0], nominal, wall, circles)
    assert found and not crosses(np.zeros(2), xy, wall[0])
    want, _ = reference(np.zeros(2), nominal, wall, circles[0], None)
    np.testing.assert_allclose(xy, want, atol=1e-12)
    np.testing.assert_allclose(xy, [2.4844, 0.0950], atol=1e-4)


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"nominal must have shape \(B, N, 2\)"):
        feasible_slots(np.zeros((2, 2)), np.zeros((2, 2)), WALL, NO_CIRCLES, None, R)
    with pytest.raises(ValueError, match=r"circles must have shape \(1, K, 3\)"):
        feasible_slots(np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), WALL, np.zeros((0, 3)), None, R)


def test_segment_distance_broadcasts_over_leading_axes():
    from formation_env.geometry import segment_distance

    seg = np.array([[0.0, 0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 0.0]])  # a segment and a point
    pts = np.array([[[1.0, 1.0], [3.0, 0.0]], [[-1.0, 0.0], [1.0, -0.5]]])
    d = segment_distance(pts, seg)
    assert d.shape == (2, 2, 2)
    np.testing.assert_allclose(d[..., 0], [[1.0, 1.0], [1.0, 0.5]])
    np.testing.assert_allclose(d[..., 1], np.linalg.norm(pts, axis=-1))


def test_slots_are_kept_apart_and_in_the_leader_room():
    """Two slots pushed onto one free spot: the second keeps 2 r + margin from the first.
    A slot seen through a door into the next room: brought back into the leader's room
    when the map names its rooms."""
    world = load_map("office")
    leader = np.array([[[18.0, 12.0]] * 2])
    nominal = np.array([[[18.0, 9.8], [18.05, 9.8]]])  # both in the wall below the room
    xy, found = feasible_slots(leader, nominal, world.segments, np.zeros((1, 0, 3)),
                               world.bounds, R)  # fmt: skip
    assert found.all()
    assert np.linalg.norm(xy[0, 0] - xy[0, 1]) >= 2 * R + SLOT_MARGIN - 1e-9
    together, _ = feasible_slots(leader, nominal, world.segments, np.zeros((1, 0, 3)),
                                 world.bounds, R, separate=False)  # fmt: skip
    assert np.linalg.norm(together[0, 0] - together[0, 1]) < 0.1
    # the leader in the goal room, the slot straight through the door in the hallway
    leader = np.array([[[16.8, 11.5]]])
    nominal = np.array([[[16.8, 9.0]]])
    rooms = np.array(list(world.rooms.values()))
    seen, _ = feasible_slots(leader, nominal, world.segments, np.zeros((1, 0, 3)),
                             world.bounds, R)  # fmt: skip
    assert seen[0, 0, 1] < 10.0  # line of sight alone: the hallway, through the door
    kept, found = feasible_slots(leader, nominal, world.segments, np.zeros((1, 0, 3)),
                                 world.bounds, R, rooms=rooms)  # fmt: skip
    assert found.all() and kept[0, 0, 1] > 10.0 + R
