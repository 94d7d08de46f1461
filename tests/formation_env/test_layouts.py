"""Procedural offices (office_random:<seed>): seeded, connected, clear, usable by env and planner."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

import formation_env
from formation_env.geometry import segment_distance
from formation_env.layouts import (
    DOOR_CLEAR,
    FURNITURE_CLEARANCE,
    GOAL_CLEAR,
    START_CLEAR,
    office_layout,
    room_graph,
)
from formation_env.tasks import EVAL_SEEDS, TRAIN_SEEDS
from formation_env.world import load_map

SEEDS = [*range(0, 40), *range(EVAL_SEEDS.start, EVAL_SEEDS.start + 20)]


def test_the_same_seed_gives_the_same_office_and_others_differ():
    a, b = office_layout(7), load_map("office_random:7")
    for field in ("segments", "circles", "doors", "start", "goal", "route"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert a.rooms == b.rooms and a.name == "office_random:7"
    shapes = {(office_layout(s).bounds, len(office_layout(s).segments)) for s in range(10)}
    assert len(shapes) > 5


@pytest.mark.parametrize("seed", SEEDS)
def test_rooms_and_doors_form_one_connected_graph_and_every_room_has_a_door(seed):
    w = office_layout(seed)
    g = room_graph(w.rooms, w.doors)
    assert nx.is_connected(g)
    assert all(g.degree(room) >= 1 for room in w.rooms)
    assert len(w.doors) == g.number_of_edges()  # every door joins two rooms, once


@pytest.mark.parametrize("seed", SEEDS)
def test_furniture_leaves_every_wall_door_start_and_goal_clear(seed):
    w = office_layout(seed)
    walls = np.concatenate([w.segments, w.doors[:, :2].repeat(2, 0).reshape(-1, 4)])
    mids = (w.doors[:, :2] + w.doors[:, 2:]) / 2
    for k, (x, y, r) in enumerate(w.circles):
        p = np.array([x, y])
        assert np.min(segment_distance(p, walls)) - r >= FURNITURE_CLEARANCE - 1e-9
        assert np.min(np.hypot(*(mids - p).T)) - r >= DOOR_CLEAR - 1e-9
        assert np.hypot(*(p - w.start[:2])) - r >= START_CLEAR - 1e-9
        assert np.hypot(*(p - w.goal)) - r >= GOAL_CLEAR - 1e-9
        others = np.delete(w.circles, k, axis=0)
        if len(others):
            gaps = np.hypot(*(others[:, :2] - p).T) - others[:, 2] - r
            assert gaps.min() >= FURNITURE_CLEARANCE - 1e-9
    goal_room = [n for n, (a, b, c, d) in w.rooms.items() if a < w.goal[0] < b and c < w.goal[1] < d]
    assert goal_room and goal_room[0] != "hallway"


def test_a_room_without_a_door_is_found_disconnected():
    rooms = {"a": (0.0, 4.0, 0.0, 4.0), "b": (4.0, 8.0, 0.0, 4.0), "c": (8.0, 12.0, 0.0, 4.0)}
    doors = np.array([[4.0, 1.0, 4.0, 2.5]])  # a-b only
    g = room_graph(rooms, doors)
    assert not nx.is_connected(g) and g.has_edge("a", "b")
    with pytest.raises(ValueError, match="does not join two rooms"):
        room_graph(rooms, np.array([[20.0, 1.0, 20.0, 2.5]]))


@pytest.mark.parametrize("seed", [0, 1, 2, TRAIN_SEEDS.start + 11, EVAL_SEEDS.start + 3])
def test_the_des_leader_plans_and_the_team_spawns_in_each_office(seed):
    from controllers.navigation.planner import plan_path

    w = office_layout(seed)
    path = plan_path(w, w.start, w.goal)
    np.testing.assert_allclose(path[-1], w.goal)
    env = formation_env.vector_env(1, scenario=f"office_random:{seed}", formation="wedge",
                                   n_followers=3, leader="des")
    obs, _ = env.reset(seed=seed)
    for _ in range(5):
        obs, *_ = env.step(np.zeros((1, 3, 2)))
    assert np.isfinite(obs).all() and env.sim.world.name == f"office_random:{seed}"


@pytest.mark.parametrize(
    "name", ["office_random:-1", "office_random:x", "office_random", "mansion:3", "office_random:1:2"]
)
def test_bad_map_names_are_refused_naming_the_forms(name):
    with pytest.raises(ValueError, match=r"scenario must be one of .* or a procedural map 'office_random:<seed>'"):
        formation_env.parallel_env(scenario=name)


def test_a_bad_layout_seed_is_refused():
    with pytest.raises(ValueError, match="layout seed must be an int >= 0, got -3"):
        office_layout(-3)
