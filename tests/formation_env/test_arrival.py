"""Episode end at team arrival, the slot infos, and the retired v0 name."""

from __future__ import annotations

import numpy as np
import pytest

import formation_env
from formation_env.geometry import slot_position

GOAL = np.array([18.0, 12.3])  # the office goal, in the upper-right room


def office_at_goal(**kw):
    """An office env (2 followers, still leader) with the team placed at the goal."""
    cfg = {
        "scenario": "office",
        "formation": [(1.2, np.pi), (1.5, 3 * np.pi / 4)],
        "leader": "stop",
        "motion_noise": False,
        **kw,
    }
    env = formation_env.parallel_env(**cfg)
    env.reset(seed=0)
    leader = np.array([*GOAL, np.pi / 2])  # facing the north wall: slots behind it
    env.sim.pose[0] = leader
    env.sim.pose[0, 1:, :2] = slot_position(leader, env.sim.slots)
    env.sim.pose[0, 1:, 2] = leader[2]
    return env


def still(env):
    return {a: np.zeros(2, np.float32) for a in env.agents}


def test_team_arrival_terminates_with_the_slot_infos():
    env = office_at_goal()
    _, _, term, trunc, infos = env.step(still(env))
    assert all(term.values()) and not any(trunc.values())
    for k, agent in enumerate(env.possible_agents):
        info = infos[agent]
        assert info["team_arrived"] and info["goal_reached"] and info["slot_feasible"]
        assert info["slot_position"].shape == (2,)
        gap = np.linalg.norm(info["pose"][:2] - info["slot_position"])
        assert info["slot_error"] == pytest.approx(gap) and gap < 0.05
        assert np.allclose(info["slot_position"], env.sim.slot_xy[0, k])


def test_terminate_on_arrival_false_keeps_stepping():
    env = office_at_goal(terminate_on_arrival=False)
    for _ in range(30):
        _, _, term, trunc, infos = env.step(still(env))
        assert not any(term.values()) and not any(trunc.values())
        assert infos["follower_0"]["team_arrived"]


@pytest.mark.parametrize("case", ["far", "no_leader"])
def test_no_arrival_without_every_follower_at_its_slot(case):
    env = office_at_goal()
    if case == "far":  # 0.8 m from its slot, in plain sight
        env.sim.pose[0, 2, :2] -= [0.8, 0.0]
    else:  # the followers hold their slots, the leader stands 1 m short of the goal
        env.sim.pose[0, :, 1] -= 1.0
    _, _, term, _, infos = env.step(still(env))
    assert not infos["follower_0"]["team_arrived"] and not any(term.values())
    assert infos["follower_0"]["goal_reached"] == (case == "far")


def test_no_arrival_while_a_follower_near_its_slot_cannot_see_the_leader():
    env = office_at_goal(formation=[(1.9, np.pi)])  # the slot 0.4 m inside the room
    env.sim.pose[0, 1, :2] = [18.0, 9.68]  # 0.72 m from it, across the wall, in the hallway
    _, _, term, _, infos = env.step(still(env))
    info = infos["follower_0"]
    assert info["goal_reached"] and info["slot_error"] < 0.75 and not info["leader_visible"]
    assert not info["team_arrived"] and not any(term.values())


def test_vector_infos_carry_team_arrival_per_world():
    venv = formation_env.vector_env(
        3, scenario="office", leader="stop", n_followers=2, motion_noise=False
    )
    venv.reset(seed=0)
    sim = venv.sim
    leader = np.array([*GOAL, np.pi / 2])
    sim.pose[1, 0] = leader  # world 1: the team at the goal
    sim.pose[1, 1:, :2] = slot_position(leader, sim.slots)
    _, _, term, _, infos = venv.step(np.zeros((3, 2, 2)))
    assert infos["team_arrived"].tolist() == [False, True, False]
    assert term[:, 0].tolist() == [False, True, False]
    assert infos["slot_position"].shape == (3, 2, 2) and infos["slot_error"].shape == (3, 2)
    np.testing.assert_allclose(
        infos["slot_error"],
        np.linalg.norm(infos["pose"][..., :2] - infos["slot_position"], axis=-1),
    )


def test_a_slot_in_a_wall_is_reported_moved():
    env = office_at_goal(formation=[(1.5, np.pi / 2)])  # left of a leader facing north...
    leader = np.array([15.0, 12.0, np.pi / 2])  # ...1 m from the west wall of the room
    env.sim.pose[0, 0] = leader
    env.sim.pose[0, 1, :2] = [15.0, 11.0]
    _, _, _, _, infos = env.step(still(env))
    nominal = slot_position(leader, env.sim.slots)[0]
    slot = infos["follower_0"]["slot_position"]
    assert nominal[0] < 14.0  # the nominal slot lies in the next room
    assert slot[0] >= 14.0 + 0.4 - 1e-9 and infos["follower_0"]["slot_feasible"]


def test_learning_leader_gets_the_goal_bonus_once():
    env = formation_env.parallel_env(
        scenario="office", leader="agent", n_followers=1, motion_noise=False, max_cycles=50
    )
    env.reset(seed=0)
    env.sim.pose[0, 0] = [*GOAL, 0.0]
    bonus = env.config.reward.goal_bonus
    rewards = [env.step(still(env))[1]["leader_0"] for _ in range(3)]
    assert rewards[0] > bonus - 1.0 and max(rewards[1:]) < 1.0


def test_the_retired_v0_name_fails_saying_what_changed():
    from pettingzoo.utils.deprecated_module import DeprecatedEnv

    from formation_env import formation_v0, formation_v1

    for factory in (formation_v0.parallel_env, formation_v0.env, formation_v0.vector_env):
        with pytest.raises(DeprecatedEnv, match=r"formation_v0 is retired, use formation_v1"):
            factory()
    with pytest.raises(DeprecatedEnv, match="team arrival"):
        formation_v0.raw_env(scenario="office")
    assert formation_v1.parallel_env().metadata["name"] == "formation_v1"
    assert formation_env.vector_env(1).metadata["name"] == "formation_v1"
    import pettingzoo

    if hasattr(pettingzoo, "make"):
        assert formation_env.REGISTRY_ID == "formation_env/formation-v1"
        assert pettingzoo.make("parallel", formation_env.REGISTRY_ID).metadata["name"] == (
            "formation_v1"
        )
        with pytest.raises(DeprecatedEnv, match="use formation_v1"):
            pettingzoo.make("parallel", "formation_env/formation-v0")
    import gymnasium

    with (
        pytest.warns(DeprecationWarning, match="out of date"),
        pytest.raises(gymnasium.error.DeprecatedEnv, match="Follower-v1"),
    ):
        gymnasium.make("formation_env/Follower-v0")


def test_terminate_on_arrival_must_be_a_bool():
    with pytest.raises(ValueError, match=r"terminate_on_arrival must be a bool, got 1"):
        formation_env.parallel_env(terminate_on_arrival=1)


def test_office_default_episode_covers_120_s():
    env = formation_env.parallel_env(scenario="office", leader="stop", n_followers=1)
    assert env.config.max_cycles is None
    assert env.config.episode_cycles * env.config.dt >= 120.0
    env.reset(seed=0)
    for step in range(1, 1501):
        _, _, term, trunc, _ = env.step(still(env))
        if trunc["follower_0"] or term["follower_0"]:
            break
    assert trunc["follower_0"] and step == env.config.episode_cycles
