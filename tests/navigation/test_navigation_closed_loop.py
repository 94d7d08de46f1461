"""Closed loop: lone DES leader in the office, wall following in the corridor, obstacle clearance."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import expert_policy
from controllers.navigation.follower import FORMS
from controllers.planner import clearance, world_walls
from formation_env.vector import FormationVectorEnv


def test_lone_leader_reaches_office_goal_without_collision():
    env = FormationVectorEnv(
        3, scenario="office", leader="des", formation=[[1.0, np.pi]], max_cycles=900
    )
    env.reset(seed=0)
    sim = env.sim
    walls = world_walls(sim.world)
    done = np.zeros(3, bool)
    clr = np.inf
    for _ in range(900):  # bounded
        out = sim.step(np.zeros((3, 1, 2)))  # the follower stays put, well behind
        live = ~done
        if live.any():
            c = clearance(sim.pose[live, 0, :2], walls, sim.circles[0]).min()
            clr = min(clr, c - sim.config.robot.radius)
        assert np.all(sim.collisions[live, 0] == 0)
        done |= out.terminated
        if done.all():
            break
    assert done.all()
    assert clr > 0.1


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("noise", [False, True])
def test_follower_holds_wall_distance_along_corridor(noise, form):
    """A follower abeam of the leader beside the wall: the singular case of Eq. 5.7."""
    env = FormationVectorEnv(
        1,
        scenario="corridor",
        leader="vc_wc",
        formation=[[1.6, np.pi / 2]],
        max_cycles=400,
        motion_noise=noise,
        sensor_noise=noise,
    )
    import dataclasses

    leader = lambda state, t: (np.full(len(t), 0.25), np.zeros(len(t)))  # noqa: E731
    env = FormationVectorEnv(1, dataclasses.replace(env.config, leader=leader))
    obs, _ = env.reset(seed=1)
    ex = expert_policy("des", env, form=form)
    d_wall = ex.config.d_wall
    gaps, states = [], []
    for k in range(350):  # bounded
        obs = env.sim.step(ex.act_batch(obs)).obs
        states.append(ex.des.state[0])
        if k > 200:  # after the approach (the dynamic form settles in ~15 s)
            gaps.append(4.0 - env.sim.pose[0, 1, 1])
    assert states.count("O2F2") > 150
    gaps = np.array(gaps)
    assert np.all(np.abs(gaps - d_wall) < 0.1), (gaps.min(), gaps.max())
    assert env.sim.collisions.sum() == 0


@pytest.mark.parametrize("form", FORMS)
def test_obstacle_avoidance_keeps_its_clearance(form):
    """Followers meeting the office furniture in the des expert stay clear of it."""
    env = FormationVectorEnv(
        2, scenario="office", leader="des", formation="wedge", n_followers=2, max_cycles=700
    )
    obs, _ = env.reset(seed=3)
    ex = expert_policy("des", env, form=form)
    sim = env.sim
    min_gap, seen = np.inf, 0
    for _ in range(700):  # bounded
        obs = sim.step(ex.act_batch(obs)).obs
        for u, q in enumerate(ex.des.state):
            if q.startswith("O3"):
                seen += 1
                b, k = divmod(u, ex.N)
                p = sim.pose[b, k + 1, :2]
                gap = np.min(
                    np.linalg.norm(sim.circles[b, :, :2] - p, axis=1) - sim.circles[b, :, 2]
                )
                min_gap = min(min_gap, gap - sim.config.robot.radius)
    assert seen > 0
    assert min_gap > 0.05


def test_follower_config_errors_name_the_field():
    env = FormationVectorEnv(1, scenario="corridor", n_followers=1)
    with pytest.raises(ValueError, match=r"FollowerConfig\.form must be one of"):
        expert_policy("des", env, form="kinematic")
    with pytest.raises(ValueError, match=r"FollowerConfig\.d_wall must be finite and > 0"):
        expert_policy("des", env, d_wall=-1.0)
    with pytest.raises(ValueError, match=r"FollowerConfig\.echo_memory must be an int >= 1"):
        expert_policy("des", env, echo_memory=0)
