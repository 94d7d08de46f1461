"""Closed loop: lone DES leader in the office, wall following in the corridor, obstacle clearance."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import expert_policy
from controllers.navigation.follower import FORMS
from controllers.navigation.planner import clearance, world_walls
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
        sim.step(np.zeros((3, 1, 2)))  # the follower stays put, well behind
        live = ~done
        if live.any():
            c = clearance(sim.pose[live, 0, :2], walls, sim.circles[0]).min()
            clr = min(clr, c - sim.config.robot.radius)
        assert np.all(sim.collisions[live, 0] == 0)
        done |= sim.goal_reached  # the leader alone: the follower never arrives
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
    for k in range(350):  # bounded, inside max_cycles: no auto-reset
        obs, _, _, _, infos = env.step(ex.act_batch(obs))
        states.append(ex.des.names()[0, 0])
        if k > 200:  # after the approach (the dynamic form settles in ~15 s)
            gaps.append(4.0 - infos["pose"][0, 0, 1])
    assert states.count("O2F2") > 150
    gaps = np.array(gaps)
    assert np.all(np.abs(gaps - d_wall) < 0.1), (gaps.min(), gaps.max())
    assert infos["robot_collisions"].sum() == 0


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
        for u, q in enumerate(ex.des.names().reshape(-1)):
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


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("geometry", ["sonar", "map"])
def test_follower_rounds_a_lone_obstacle_clear_of_it_and_returns_to_formation(form, geometry):
    """One follower whose slot line runs through a post: held back by it, it enters O3F2
    (β1), rounds the post at no less than its rounding floor (robot radius + 0.1 m from
    the post's surface, less the offset point's lag), never touches it, and is back in
    pure formation keeping (O1F2) once past it."""
    import dataclasses
    import math

    from controllers.navigation.follower import _follower_perception

    leader = lambda state, t: (np.full(len(t), 0.3), np.zeros(len(t)))  # noqa: E731
    post, radius, body = np.array([6.0, 1.5]), 0.4, 0.3
    for seed in range(3):
        env = FormationVectorEnv(
            1,
            scenario="obstacles",
            leader=leader,
            formation=[[2.5, math.pi - math.asin(1.5 / 2.5)]],  # 1.5 m left of the leader
            max_cycles=400,
            warmup_steps=0,
        )
        env.reset(seed=seed)
        sim = env.sim
        sim.pose[0, :2] = [[0.0, 0.0, 0.0], [-2.0, 1.5, 0.0]]
        sim.circles[0] = [[100.0 + 5.0 * i, 100.0, 0.1] for i in range(sim.circles.shape[1])]
        sim.circles[0, 0] = [*post, radius]  # the only obstacle, on the follower's line
        perception = dataclasses.replace(_follower_perception(), geometry=geometry)
        ex = expert_policy("des", env, form=form, perception=perception)
        obs, episodes, first, was = sim.observations(), 0, [], False
        for _ in range(380):  # bounded; the leader reaches the arena wall at ~390
            obs = sim.step(ex.act_batch(obs)).obs
            avoiding = ex.des.names()[0, 0].startswith("O3")
            episodes += avoiding and not was
            was = avoiding
            if avoiding and episodes == 1:
                first.append(np.linalg.norm(sim.pose[0, 1, :2] - post) - radius - body)
        assert len(first) > 10, seed
        assert min(first) > 0.1 - 0.05, (seed, min(first))
        assert sim.collisions[0, 1] == 0
        assert sim.pose[0, 1, 0] > post[0] + 1.0, seed  # past the post
        assert ex.des.names()[0, 0] == "O1F2", seed


def test_follower_config_errors_name_the_field():
    env = FormationVectorEnv(1, scenario="corridor", n_followers=1)
    with pytest.raises(ValueError, match=r"FollowerConfig\.form must be one of"):
        expert_policy("des", env, form="kinematic")
    with pytest.raises(ValueError, match=r"FollowerConfig\.d_wall must be finite and > 0"):
        expert_policy("des", env, d_wall=-1.0)
    with pytest.raises(ValueError, match=r"FollowerConfig\.echo_memory must be an int >= 1"):
        expert_policy("des", env, echo_memory=0)
    with pytest.raises(ValueError, match=r"FollowerConfig\.feed_forward_tau must be finite"):
        expert_policy("des", env, feed_forward_tau=-0.1)


def test_a_follower_that_cannot_back_off_hands_the_turn_to_its_mate():
    """Two followers jammed 0.7 m apart: the later one (follower_2) backs off; once
    it has tried for ``yield_after`` without moving, follower_0 backs off instead."""
    env = FormationVectorEnv(1, scenario="office", leader="des", formation="line", n_followers=4)
    obs, _ = env.reset(seed=0)
    ex = expert_policy("des", env)
    ex.act_batch(obs)  # the followers broadcast: the channel knows them
    ch, cfg = env.scripted_leader.channel, ex.config
    own = ch.pose.copy()
    own[0, 0, :2], own[0, 2, :2] = (3.0, 8.0), (3.7, 8.0)
    own[0, 1, :2], own[0, 3, :2] = (10.0, 8.0), (12.0, 8.0)  # the others far off
    ch.pose[:] = own
    v, w = np.full((1, 4), 0.3), np.zeros((1, 4))
    ex.stuck_for[:] = 0.0
    ex.stuck_for[0, 0] = cfg.yield_after  # follower_0 held back by follower_2
    ex.backing[:] = 0.0
    far = (np.full((1, 4, 3), 1e3), np.zeros((1, 4), bool))  # no leader about
    v1, _ = ex._yield(own, v, w, *far)
    assert v1[0, 2] < 0.0 and v1[0, 0] > 0.0  # the later one reverses
    ex.back_blocked[0, 2] = cfg.yield_after  # ... but its way back is shut
    ex.stuck_for[0, 0] = cfg.yield_after
    v2, _ = ex._yield(own, v, w, *far)
    assert v2[0, 0] < 0.0, v2  # now follower_0 gives way
    assert v2[0, 1] == 0.3 and v2[0, 3] == 0.3  # the ones far off drive on


def test_the_team_arrives_after_a_sharp_start_in_the_furniture():
    """``obstacles`` seed 7: the leader starts facing east, its plan goes north. With its
    trail laid along the first heading the rear-left follower ended up in front of the
    leader and backed off before it for good (the team never arrived); with the trail
    laid behind the plan's way the team arrives."""
    env = FormationVectorEnv(1, scenario="obstacles", leader="des")
    obs, _ = env.reset(seed=7)
    ex = expert_policy("des", env)
    arrived = False
    for _ in range(1500):  # bounded: the episode ends at team arrival
        obs, _, terminated, truncated, infos = env.step(ex.act_batch(obs))
        if terminated[0].any() or truncated[0].any():
            arrived = bool(infos["team_arrived"][0])
            break
    assert arrived and not env.sim.collisions.any()


def test_a_follower_gives_way_to_its_leader_only_nose_to_nose():
    """Held back for ``yield_after``: follower_0 0.7 m in front of its leader, facing it,
    reverses; follower_1 as near but behind the leader, follower_2 in front but facing
    away, and follower_3 in front but with its leader unknown, drive on."""
    env = FormationVectorEnv(1, scenario="office", leader="des", formation="line", n_followers=4)
    obs, _ = env.reset(seed=0)
    ex = expert_policy("des", env)
    ex.act_batch(obs)
    # each follower with its own view of the leader, 10 m apart (no mates about)
    base = np.array([[[10.0 * k, 8.0, 0.0] for k in range(4)]])
    leader = base.copy()  # facing +x
    own = base + np.array([[[0.7, 0.0, np.pi], [-0.7, 0, 0], [0.7, 0.3, 0], [0.7, 0.0, np.pi]]])
    ex.channel.pose[:] = own
    ex.stuck_for[:] = ex.config.yield_after
    ex.backing[:], ex.back_blocked[:] = 0.0, 0.0
    known = np.array([[True, True, True, False]])
    v, _ = ex._yield(own, np.full((1, 4), 0.3), np.zeros((1, 4)), leader, known)
    assert v[0, 0] < 0.0 and np.all(v[0, 1:] == 0.3), v


def test_a_column_keeps_its_slots_behind_the_measured_leader_down_the_corridor():
    """Four followers in a column behind the DES leader, which lays their references
    from its own noisy measured pose: every follower holds its slot within 0.2 m at
    the median over the whole run, and the last one is no farther back than the first
    by more than 0.1 m (the reference's jitter once cost each 0.2-0.4 m of lag, growing
    down the column)."""
    env = FormationVectorEnv(
        2, scenario="corridor", leader="des", formation="column", n_followers=4,
        terminate_on_arrival=False,
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    ex = expert_policy("des", env)
    sim, err = env.sim, []
    for _ in range(500):  # bounded: 50 s of the ~60 s run down the corridor
        obs = sim.step(ex.act_batch(obs)).obs
        err.append(sim.slot_error.copy())
        assert sim.collisions.sum() == 0
    median = np.median(np.stack(err)[100:], axis=(0, 1))  # after the first 10 s
    assert np.all(median < 0.2), median
    assert median[-1] - median[0] < 0.1, median


@pytest.mark.parametrize(
    ("formation", "seed"),
    [("wedge", 5), ("diamond", 0), ("triangle", 3), ("triangle", 1), ("line", 14), ("line", 1000)],
)
def test_the_team_arrives_together_in_the_office_goal_room(formation, seed):
    """Four followers behind the DES leader through the office: every one ends within
    the arrival tolerance of its feasible slot, in the goal room, inside 120 s, and no
    robot touches anything. (Cases that once deadlocked: three followers locking each
    other in the goal door (wedge 5); a settle pose whose first slots box the last
    follower in (diamond 0); one whose way in was a gap 1 cm wider than the body
    (triangle 1); a leader that turned to its settle heading at its lagging team's
    pace, sweeping the slots round for 30 s (line 1000).)"""
    env = FormationVectorEnv(
        1, scenario="office", leader="des", formation=formation, n_followers=4,
        max_cycles=1200,
    )  # fmt: skip
    obs, _ = env.reset(seed=seed)
    ex = expert_policy("des", env)
    sim, arrived = env.sim, False
    for _ in range(1200):  # bounded: the episode ends at team arrival
        obs, _, terminated, truncated, infos = env.step(ex.act_batch(obs))
        assert infos["robot_collisions"][0].sum() == 0
        if terminated[0].any() or truncated[0].any():
            arrived = bool(infos["team_arrived"][0])
            break
    assert arrived, (formation, seed, sim.slot_error[0])
    x0, x1, y0, y1 = sim.world.rooms["upper_right"]
    pose = infos["pose"][0]
    assert np.all((x0 < pose[:, 0]) & (pose[:, 0] < x1) & (y0 < pose[:, 1]) & (pose[:, 1] < y1))


def test_a_follower_cut_off_in_the_next_room_rejoins_and_the_team_arrives(monkeypatch):
    """The office's default team (wedge, 5 followers) with its last follower started in
    the room above the start, through the wall: no lane of the trail can be entered
    from there, so its reference is led round the walls (the team layer's cut-off
    rule), and the follower, which has never seen its leader, tracks it (the reference
    comes over the channel). It once stood there for good and the team never arrived;
    now it arrives at 162 s (a five-follower wedge is slow through the office)."""
    from formation_env.sim import Simulator

    spawn = Simulator._spawn

    def cut_off(self, rng, circles):
        pose, w = spawn(self, rng, circles)
        pose[5, :2] = (0.5, 10.8)  # the upper-left room; the door is at x 3.0-4.6
        return pose, w

    monkeypatch.setattr(Simulator, "_spawn", cut_off)
    env = FormationVectorEnv(1, scenario="office", leader="des", max_cycles=2500)
    obs, _ = env.reset(seed=1)
    ex = expert_policy("des", env)
    arrived, left = False, False
    for _ in range(2500):  # bounded: the episode ends at team arrival
        obs, _, terminated, truncated, infos = env.step(ex.act_batch(obs))
        left |= bool(env.sim.pose[0, 5, 1] < 10.0)  # through the door, into the start room
        if terminated[0].any() or truncated[0].any():
            arrived = bool(infos["team_arrived"][0])
            break
    assert left and arrived, env.sim.slot_error[0]


def test_a_follower_nose_to_nose_with_its_leader_gives_way(monkeypatch):
    """``obstacles`` seed 7 with the trail laid along the leader's first heading (the
    sharp-start rule off, as it was): at about 57 s the third follower stands in front
    of its leader in the furniture, facing it (its reference lies behind the leader).
    Each braked for the other and neither went round (followers skip the leader's
    echoes as obstacles, the leader its followers'), so they stood nose to nose and
    touched 39 times in the episode; the follower now backs off for its leader as for a
    team mate of lower index."""
    monkeypatch.setattr("controllers.navigation.leader._SHARP_START", 10.0)
    env = FormationVectorEnv(1, scenario="obstacles", leader="des")
    obs, _ = env.reset(seed=7)
    ex = expert_policy("des", env)
    for _ in range(700):  # 70 s; bounded
        obs, *_ = env.step(ex.act_batch(obs))
    assert not env.sim.collisions.any(), env.sim.collisions


def test_the_last_follower_settles_soon_after_the_leader_arrives():
    """Triangle, office seed 0: the followers come through the goal door one behind the
    other, each reference queued behind the mate in its way instead of waiting where it
    is until the way is clear, so the team arrives within 14 s of its leader (it took
    20 s while each waited for the one before to settle)."""
    env = FormationVectorEnv(
        1, scenario="office", leader="des", formation="triangle", n_followers=4,
        max_cycles=1200,
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    ex = expert_policy("des", env)
    leader_at = team_at = None
    for k in range(1200):  # bounded: the episode ends at team arrival
        obs, _, terminated, truncated, infos = env.step(ex.act_batch(obs))
        if leader_at is None and infos["goal_reached"][0]:
            leader_at = k
        if infos["team_arrived"][0]:
            team_at = k
        if terminated[0].any() or truncated[0].any():
            break
    assert leader_at is not None and team_at is not None
    assert (team_at - leader_at) * env.config.dt <= 14.0, (leader_at, team_at)


def _office_contact_free(formation, seed, steps, **config):
    """Run an office episode of the DES team for ``steps``; no robot may touch anything."""
    env = FormationVectorEnv(
        1, scenario="office", formation=formation, n_followers=4, leader="des",
        terminate_on_arrival=False, max_cycles=steps + 1,
    )  # fmt: skip
    obs, _ = env.reset(seed=seed)
    ex = expert_policy("des", env, **config)
    sim = env.sim
    moved = np.zeros(4)
    for _ in range(steps):  # bounded, inside max_cycles
        before = sim.pose[0, 1:, :2].copy()
        obs = sim.step(ex.act_batch(obs)).obs
        moved += np.linalg.norm(sim.pose[0, 1:, :2] - before, axis=-1)
        assert not sim.contact[0].any(), f"contact at {sim.step_count[0] * sim.config.dt:.1f} s"
    assert np.all(moved > 3.0)  # the followers travelled on, not stopped short


def test_followers_brake_for_a_team_mate_crossing_their_way():
    """Office diamond, seed 15: two followers meet at 19 s while one crosses the other's
    way (so they do with the defaults); counted where it would stop if it braked
    (``stop_outlines``), the crossing mate is braked for in time."""
    _office_contact_free("diamond", 15, 200, stop_outlines=True)


def test_held_heading_keeps_a_follower_off_the_door_jamb():
    """Office wedge, seed 4: without ``hold_heading`` a follower turning in the door
    swings into the jamb at 68 s (the turn outran braking)."""
    _office_contact_free("wedge", 4, 700, hold_heading=True, stop_outlines=False)


@pytest.mark.parametrize("field", ["hold_heading", "stop_outlines"])
def test_follower_config_names_a_non_bool_switch(field):
    from controllers.navigation.follower import FollowerConfig

    with pytest.raises(TypeError, match=f"FollowerConfig.{field} must be a bool, got 1"):
        FollowerConfig(**{field: 1})
