"""The navigation baseline: each metric on a synthetic trace with a known failure, and a
tiny end-to-end run of the CLI."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from baselines import navigation as nav
from formation_env.world import load_map

DT = 0.1
OFFICE = load_map("office")
ROOMS = np.array(list(OFFICE.rooms.values()))
FOLLOWER_STATES = ("O1F1", "O1F2", "O2F1", "O2F2", "O3F1", "O3F2")
LEADER_STATES = ("O1G1", "O1G2", "O2G1", "O2G2", "O3G1", "O3G2")


def straight_leader(T, B, N, v=0.05, start=(2.0, 7.0)):
    """Poses (T, B, N + 1, 3): the leader drives east at v per step, followers 1 m behind."""
    pose = np.zeros((T, B, N + 1, 3))
    x = start[0] + v * np.arange(T)
    pose[:, :, 0, 0] = x[:, None]
    pose[:, :, 0, 1] = start[1]
    pose[:, :, 1:, 0] = x[:, None, None] - 1.0
    pose[:, :, 1:, 1] = start[1]
    return pose


def test_windows_split_episode_and_settle():
    T, t_max, settle = 14, 10, 3
    team = np.zeros((T, 3), bool)
    team[5:, 0] = True  # arrives at step 5 and stays
    team[12, 2] = True  # after the deadline: not an arrival
    arrival, episode, window, end = nav.windows(team, t_max, settle)
    assert arrival.tolist() == [5, -1, -1]
    assert episode[:, 0].nonzero()[0].tolist() == [1, 2, 3, 4, 5]
    assert episode[:, 1].nonzero()[0].tolist() == list(range(1, 11))
    assert end.tolist() == [8, 10, 10]
    assert window[:, 0].nonzero()[0].tolist() == list(range(9))


def test_slot_shares_count_every_episode_step():
    err = np.array([0.1, 0.4, 0.8, 2.0, 0.2])[:, None, None] * np.ones((1, 1, 2))
    err[:, 0, 1] = 5.0  # follower 1 never near
    episode = np.array([False, True, True, True, True])[:, None]  # step 0 not counted
    shares = nav.slot_shares(err, episode)
    np.testing.assert_allclose(shares[0, 0], [0.25, 0.5, 0.75])
    np.testing.assert_allclose(shares[0, 1], [0.0, 0.0, 0.0])


def test_stuck_follower_is_caught_and_a_moving_one_is_not():
    T, B, N = 500, 2, 2
    pose = straight_leader(T, B, N)  # the leader moves 15 m in 30 s
    pose[:, 0, 1, :2] = pose[0, 0, 1, :2]  # world 0, follower 0 never leaves the start
    episode = np.ones((T, B), bool)
    stuck = nav.stuck_followers(pose, episode, steps=300)
    assert stuck.tolist() == [[True, False], [False, False]]
    # a leader that waits too: nobody is stuck
    pose[:, :, 0, :2] = pose[0, :, 0, :2]
    assert not nav.stuck_followers(pose, episode, steps=300).any()


def test_wrong_room_entered_or_ended_and_a_peek_through_the_door():
    T, B, N = 300, 1, 4
    pose = np.zeros((T, B, N + 1, 3))
    t = np.linspace(0.0, 1.0, T)
    # the leader goes from the hallway (16.8, 7) up through the right door to (16.8, 12)
    pose[:, 0, 0, :2] = np.stack([np.full(T, 16.8), 7.0 + 5.0 * t], -1)
    pose[:, 0, 1, :2] = pose[:, 0, 0, :2] - [0.0, 1.0]  # follows it: fine
    pose[:, 0, 2, :2] = [11.3, 8.0]  # wanders into the upper-middle room, then follows
    pose[100:150, 0, 2, :2] = [11.3, 11.0]
    pose[150:, 0, 2, :2] = pose[150:, 0, 0, :2] - [0.5, 1.0]
    pose[:, 0, 3, :2] = [12.0, 8.0]  # stays in the hallway: ends in another room
    pose[:, 0, 4, :2] = [11.3, 8.0]  # its centre 0.1 m past the middle door, body not in
    pose[50:60, 0, 4, :2] = [11.3, 10.1]
    pose[60:, 0, 4, :2] = pose[60:, 0, 0, :2] - [-0.5, 1.0]
    window = np.ones((T, B), bool)
    wrong = nav.wrong_room(pose, ROOMS, window, np.array([T - 1]), radius=0.3)
    assert wrong.tolist() == [[False, True, True, False]]
    assert not nav.wrong_room(pose, np.zeros((0, 4)), window, np.array([T - 1]), 0.3).any()


def test_chattering_follower_shows_in_transitions_and_short_visits():
    T, B, N = 601, 1, 2  # 60 s
    codes = np.full((T, B, N), FOLLOWER_STATES.index("O1F2"))
    codes[100:150:2, 0, 0] = FOLLOWER_STATES.index("O2F2")  # 25 one-step visits
    codes[200:400, 0, 1] = FOLLOWER_STATES.index("O3F2")  # one 20 s visit
    episode = np.zeros((T, B), bool)
    episode[1:301] = True  # the episode ends at step 300 (30 s): the settle is not counted
    trans, short = nav.des_rates(codes, episode, DT)
    minutes = 300 * DT / 60.0
    assert trans[0, 0] == pytest.approx(50 / minutes)  # 25 visits: in and out
    assert short[0, 0] == pytest.approx(49 / minutes)  # each visit, and each return between
    assert trans[0, 1] == pytest.approx(1 / minutes) and short[0, 1] == 0.0  # in at 20 s


def test_door_lag_only_while_the_leader_passes_a_door():
    T, B, N = 200, 1, 1
    pose = np.zeros((T, B, N + 1, 3))
    pose[:, 0, 0, :2] = np.stack([np.full(T, 16.8), np.linspace(7.0, 13.0, T)], -1)
    pose[:, 0, 1, :2] = pose[:, 0, 0, :2] - [0.0, 4.0]  # 3 m more than d^d = 1 behind
    episode = np.ones((T, B), bool)
    lag, passing = nav.door_lag(pose, OFFICE.doors, np.array([1.0]), episode)
    y = pose[:, 0, 0, 1]
    assert passing[:, 0].tolist() == (np.abs(y - 10.0) < 1.0).tolist()
    np.testing.assert_allclose(lag[passing], 3.0)
    _, none = nav.door_lag(pose, np.zeros((0, 4)), np.array([1.0]), episode)
    assert not none.any()


def test_contacts_split_into_episode_and_settle():
    col = np.zeros((10, 2, 3), int)
    col[3:, 0, 1] = 1  # world 0, follower 0 touches at step 3 (episode)
    col[8:, 0, 0] = 1  # the leader at step 8 (settle)
    ep, settle = nav.contacts(col, stop=np.array([5, 9]), end=np.array([9, 9]))
    assert ep.tolist() == [[0, 1, 0], [0, 0, 0]]
    assert settle.tolist() == [[1, 0, 0], [0, 0, 0]]


def test_median_error_in_the_avoidance_states_only():
    codes = np.array([[[1, 3]], [[5, 3]], [[1, 1]]])  # O1F2/O2F2, O3F2/O2F2, O1F2/O1F2
    e_d = np.array([[[9.0, -0.2]], [[0.4, 0.6]], [[9.0, 9.0]]])
    episode = np.ones((3, 1), bool)
    assert nav.median_abs_in_states(e_d, codes, [3, 5], episode) == pytest.approx(0.4)
    assert nav.median_abs_in_states(e_d, codes, [4], episode) is None


def test_column_lag_per_queue_position():
    T, B, N = 50, 2, 3
    pose = straight_leader(T, B, N)
    d = np.array([1.0, 2.0, 3.0])
    pose[:, :, 1:, 0] = pose[:, :, :1, 0] - d - [0.0, 0.5, 1.5]  # trailing 0, 0.5, 1.5 m
    pose[:, :, 1:, 1] += [0.3, -0.3, 0.0]  # lateral offsets do not count
    lag = nav.column_lag(pose, OFFICE_AXIS, d, np.ones((T, B), bool))
    np.testing.assert_allclose(lag, [[0.0, 0.5, 1.5]] * 2)


OFFICE_AXIS = np.array([0.0, 2.0, 30.0, 2.0])


def synthetic_trace(T=700, B=2, N=2, arrive=(400, -1)):
    pose = straight_leader(T, B, N)
    team = np.zeros((T, B), bool)
    for b, a in enumerate(arrive):
        if a >= 0:
            team[a:, b] = True
    slot_xy = pose[:, :, :1, :2] + [-1.0, 0.0]
    pose[:, 1, 2, :2] = pose[0, 1, 2, :2]  # world 1, follower 1 stuck at the start
    err = np.linalg.norm(pose[:, :, 1:, :2] - slot_xy, axis=-1)
    codes = np.full((T, B, N), 1)
    codes[:, 1, 1] = 0  # ... in O1F1
    return nav.Trace(
        pose=pose,
        slot_xy=np.repeat(slot_xy, N, axis=2),
        slot_found=np.ones((T, B, N), bool),
        slot_error=err,
        e_d=np.zeros((T, B, N)),
        collisions=np.zeros((T, B, N + 1), int),
        goal_reached=team.copy(),
        team_arrived=team,
        leader_state=np.ones((T, B), int),
        follower_state=codes,
        leader_names=LEADER_STATES,
        follower_names=FOLLOWER_STATES,
        circles=np.zeros((B, 0, 3)),
        slots=np.array([[1.0, np.pi, 0.0], [1.0, np.pi, 0.0]]),
        dt=DT,
        t_max=600,
        settle=100,
    )


def test_summary_and_table_mark_the_failures():
    world = load_map("obstacles")
    summary, rows = nav.summarize(synthetic_trace(), world, 0.3)
    assert summary["team_arrivals"] == 1 and summary["leader_arrivals"] == 1
    assert summary["stuck"] == 1 and summary["ending_lost"] == 1
    assert summary["arrival_time"].tolist() == [pytest.approx(40.0)]
    assert len(rows) == 4 and rows[3]["stuck"] and not rows[0]["stuck"]
    table = nav.map_table("obstacles", [("table3_1", "static", summary)])
    assert "| team arrivals | ≥ 2/2 | 1/2 **not met** |" in table
    assert "| contacts, episode + settle (leader's) | 0 | 0 + 0 (0) met |" in table
    office = nav.map_table("office", [("wedge", "static", summary)])
    assert "| stuck followers | 0 | 1/4 **not met** |" in office
    assert "| followers ending in O1F1 | 0 | 1/4 **not met** |" in office
    both = nav.map_table("office", [("wedge", "static", summary), ("wedge", "dynamic", summary)])
    assert "| dynamic no worse than static | all of the above | – | met |" in both
    # a row only one run has (the column's lag) keeps its place, "–" in the others
    column = {**summary, "column_lag": np.array([0.1, -0.5])}
    worse = {**column, "stuck": 2, "column_lag": np.array([0.1, 0.6])}
    table = nav.map_table(
        "corridor",
        [("line", "static", summary), ("column", "static", column), ("column", "dynamic", worse)],
    )
    assert "| lag per queue position [m] | ≤ 0.3 (column) | – | 0.10 / -0.50 **not met** |" in table
    assert "| – | – | **not met**: stuck, column_lag |" in table


def test_tiny_cli_run_writes_tables_rows_and_figures(tmp_path, capsys):
    argv = ["--quick", "--maps", "office", "corridor", "--seeds", "2", "--max-seconds", "3"]
    argv += ["--settle-seconds", "1", "--no-progress", "--out", str(tmp_path)]
    assert nav.main(argv) == 0
    text = capsys.readouterr().out
    assert "## office" in text and "## corridor" in text
    assert "| team arrivals ≤ 120 s | ≥ 2/2 | 0/2 **not met** |" in text
    assert "lag per queue position" in text  # column on the corridor
    with (tmp_path / "navigation.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 4  # maps x seeds x followers
    assert {(r["map"], r["formation"]) for r in rows} == {
        ("office", "wedge"),
        ("corridor", "column"),
    }
    assert all(r["team_arrived"] == "False" for r in rows)
    for name in ("paths", "errors", "des"):
        for m in ("office", "corridor"):
            assert (tmp_path / f"nav_{m}_{name}.png").stat().st_size > 5_000
    assert (tmp_path / "nav_office.gif").stat().st_size > 1_000
    assert (tmp_path / "navigation.md").read_text().startswith("# Chapter 5 navigation")


def test_state_adapter_shapes_and_names():
    from formation_env.vector import FormationVectorEnv

    env = FormationVectorEnv(3, scenario="office", leader="des", formation="wedge", n_followers=2)
    obs, _ = env.reset(seed=0)
    policy = nav.make_policy(env, "static")
    policy.act_batch(obs)
    lead, fol, lnames, fnames = nav.des_state_codes(env, policy)
    assert lead.shape == (3,) and fol.shape == (3, 2)
    assert lead.dtype == fol.dtype == np.int64
    assert set(lnames) == set(LEADER_STATES) and set(fnames) == set(FOLLOWER_STATES)
    assert 0 <= fol.min() and fol.max() < len(fnames)
