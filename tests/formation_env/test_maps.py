"""Map files: the obstacles field and its goal, room/door/axis annotations, defaults."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from formation_env.profiles import profile_command
from formation_env.world import MAPS, load_map


def test_obstacles_has_a_goal_behind_a_seeded_field():
    m = load_map("obstacles")
    assert m.goal is not None and m.default_leader == "des"
    spec = m.random_circles
    x0, x1, y0, y1 = spec["region"]
    keep = np.array(spec["keep_clear"])
    start, goal = m.start[:2], m.goal
    crossing = 0
    for seed in range(20):
        c = m.sample_circles(np.random.default_rng(seed))
        assert len(c) == spec["count"]
        assert np.all((c[:, 0] - c[:, 2] >= x0) & (c[:, 0] + c[:, 2] <= x1))
        assert np.all((c[:, 1] - c[:, 2] >= y0) & (c[:, 1] + c[:, 2] <= y1))
        gap = np.hypot(*(c[:, None, :2] - keep[None, :, :2]).transpose(2, 0, 1))
        assert np.all(gap >= keep[None, :, 2] + c[:, None, 2])  # start and goal stay clear
        # circles within 1 m of the straight line start -> goal: the leader must avoid
        e = (goal - start) / np.linalg.norm(goal - start)
        rel = c[:, :2] - start
        lateral = np.abs(rel[:, 0] * e[1] - rel[:, 1] * e[0])
        crossing += np.any(lateral < c[:, 2] + 1.0)
    assert crossing >= 15  # in most seeds the direct line is blocked


def test_vc_wc_circle_on_obstacles_stays_inside_the_arena():
    m = load_map("obstacles")
    t = np.arange(0.0, 130.0, 0.1)  # one full turn (2 pi / 0.05 = 126 s)
    v, w = profile_command("vc_wc", t)
    theta = m.start[2] + np.cumsum(w) * 0.1
    xy = m.start[:2] + np.cumsum(np.stack([v * np.cos(theta), v * np.sin(theta)], -1) * 0.1, 0)
    x0, x1, y0, y1 = m.bounds
    reach = 3.0 + 0.3 + 0.5  # the table3_1 slots reach 3 m from the leader, plus a body
    assert xy[:, 0].min() - reach > x0 and xy[:, 0].max() + reach < x1
    assert xy[:, 1].min() - reach > y0 and xy[:, 1].max() + reach < y1
    assert np.linalg.norm(xy - m.goal, axis=1).min() > 1.0  # the circle misses the goal


def test_office_rooms_and_doors():
    m = load_map("office")
    assert set(m.rooms) == {
        "upper_left",
        "upper_middle",
        "upper_right",
        "lower_left",
        "lower_middle",
        "lower_right",
        "hallway",
    }
    assert m.doors.shape == (6, 4)
    width = np.hypot(m.doors[:, 2] - m.doors[:, 0], m.doors[:, 3] - m.doors[:, 1])
    np.testing.assert_allclose(width, 1.6)
    hall = m.rooms["hallway"]
    # each door lies on a wall line between the hallway and one room, and in no wall
    for x1, y1, x2, y2 in m.doors:
        assert y1 == y2 and y1 in (hall[2], hall[3])
        mid = np.array([(x1 + x2) / 2, y1])
        a, e = m.segments[:, :2], m.segments[:, 2:] - m.segments[:, :2]
        u = np.clip(np.sum((mid - a) * e, 1) / np.sum(e * e, 1), 0.0, 1.0)
        jamb = np.linalg.norm(a + u[:, None] * e - mid, axis=1).min()
        assert jamb == pytest.approx(0.8)  # the middle of a 1.6 m door: no wall there
    # the rooms tile the map: every free point lies in exactly one (boundaries aside)
    rng = np.random.default_rng(0)
    pts = rng.uniform([0, 0], [20, 14], (2000, 2))
    inside = np.array(
        [[r[0] < x < r[1] and r[2] < y < r[3] for r in m.rooms.values()] for x, y in pts]
    )
    assert np.all(inside.sum(1) == 1)
    assert m.goal is not None and m.rooms["upper_right"][0] < m.goal[0]


def test_corridor_axis_and_default_episode_lengths():
    corridor = load_map("corridor")
    assert corridor.axis is not None and corridor.axis[2] > corridor.axis[0]  # +x
    assert corridor.rooms == {} and corridor.doors.shape == (0, 4)
    lengths = {name: formation_env.FormationConfig(scenario=name).episode_cycles for name in MAPS}
    assert lengths == {"open": 1000, "obstacles": 1500, "corridor": 1000, "office": 1500}
    assert formation_env.FormationConfig(scenario="office", max_cycles=7).episode_cycles == 7


def test_a_bad_room_names_the_map_and_room(monkeypatch):
    import json

    from formation_env import world

    raw = json.loads(
        world.resources.files("formation_env").joinpath("maps/office.json").read_text()
    )
    raw["rooms"]["hallway"] = [20.0, 0.0, 4.0, 10.0]

    class Fake:
        def joinpath(self, _):
            return self

        def read_text(self):
            return json.dumps(raw)

    monkeypatch.setattr(world.resources, "files", lambda _: Fake())
    with pytest.raises(ValueError, match=r"map 'office': room 'hallway' must be"):
        load_map("office")
