"""Automata composition, the supervisors of thesis Sec. 5.4 and the transition log."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.navigation.des import (
    FOLLOWER_BEHAVIOURS,
    FOLLOWER_TABLE,
    LEADER_TABLE,
    SupervisedDES,
    follower_des,
    goal_automaton,
    leader_des,
    obstacle_automaton,
    parallel,
)


def test_leader_composition_states_and_transitions():
    plant, _ = leader_des()
    assert plant.states == ("O1G1", "O1G2", "O2G1", "O2G2", "O3G1", "O3G2")
    assert plant.initial == "O1G1"
    assert plant.controllable == {"alpha2", "alpha3", "beta4", "beta5"}
    # private events interleave: |O transitions| * |G states| + |G transitions| * |O states|
    assert len(plant.transitions) == 7 * 2 + 3 * 3
    assert plant.step("O1G2", "beta1") == "O3G2"
    assert plant.step("O2G1", "beta1") == "O3G1"
    assert plant.step("O3G2", "alpha1") == "O3G1"
    assert plant.step("O2G2", "beta2") is None
    assert plant.step("O3G1", "beta2") is None


def test_follower_composition():
    plant, _ = follower_des()
    assert set(plant.states) == {f"O{i}F{j}" for i in (1, 2, 3) for j in (1, 2)}
    assert plant.step("O1F2", "gamma1") == "O1F1"
    assert plant.step("O3F1", "gamma2") == "O3F2"
    assert plant.step("O2F2", "gamma3") == "O2F2"


def test_shared_events_synchronize():
    a = obstacle_automaton()
    b = parallel(a, a, sep="|")
    # every event is shared: both copies move together, so only the diagonal is reachable
    assert set(b.states) == {"O1|O1", "O2|O2", "O3|O3"}


@pytest.mark.parametrize("which", ["leader", "follower"])
def test_supervisor_enables_exactly_the_table(which):
    plant, sup = leader_des() if which == "leader" else follower_des()
    table = LEADER_TABLE if which == "leader" else FOLLOWER_TABLE
    spec = {
        "leader": {
            "O1G1": "xxxx",
            "O1G2": "xxxx",
            "O2G1": "0x1x",
            "O2G2": "x01x",
            "O3G1": "0xx1",
            "O3G2": "x1x1",
        },
        "follower": {
            "O1F1": "xxx",
            "O1F2": "1xx",
            "O2F1": "x1x",
            "O2F2": "11x",
            "O3F1": "xx1",
            "O3F2": "1x1",
        },
    }[which]
    events = (
        ("alpha2", "alpha3", "beta4", "beta5")
        if which == "leader"
        else ("gamma3", "beta4", "beta5")
    )
    for q, code in spec.items():
        for e, c in zip(events, code):
            assert sup.decision(q, e) is {"1": True, "0": False, "x": None}[c], (q, e)
            assert sup.allows(q, e) == (c != "0")
        assert sup.enabled(q) == {e for e, c in zip(events, code) if c == "1"}
    assert set(table) == set(plant.states)


def test_supervisor_blocks_goal_computation_near_obstacles_and_logs():
    plant, sup = leader_des()
    from controllers.navigation.des import LEADER_BEHAVIOURS

    des = SupervisedDES(plant, sup, LEADER_BEHAVIOURS, 2)
    first = np.array([True, False])
    np.testing.assert_array_equal(des.fire("beta1", first, 1.0), first)  # O1G1 -> O3G1
    assert not des.fire("alpha2", first, 1.1).any()  # disabled in O3G1 (Table 5.1)
    assert des.behaviour(0) == "reactive_avoidance"
    assert des.fire("beta3", first, 2.0)[0]
    assert des.fire("alpha2", first, 2.1)[0]
    assert list(des.names()) == ["O1G2", "O1G1"]
    assert [(t.unit, t.source, t.event, t.target) for t in des.log] == [
        (0, "O1G1", "beta1", "O3G1"),
        (0, "O3G1", "beta3", "O1G1"),
        (0, "O1G1", "alpha2", "O1G2"),
    ]
    assert des.fire("alpha3", first)[0]  # self-loop: allowed, not a state change
    assert len(des.log) == 3
    np.testing.assert_array_equal(des.transitions, [3, 0])
    assert des.transitions_per_minute(60.0, where=first) == 3.0
    # only the second visit of O1G1 (2.0 s to 2.1 s) is shorter than 0.5 s
    np.testing.assert_array_equal(des.short_visits, [1, 0])
    des.reset(first, time=5.0)
    assert list(des.names()) == ["O1G1", "O1G1"] and des.transitions[0] == 0


def test_log_is_a_bounded_ring():
    plant, sup = leader_des()
    from controllers.navigation.des import LEADER_BEHAVIOURS

    des = SupervisedDES(plant, sup, LEADER_BEHAVIOURS, (3, 2), log_size=4)
    for k in range(5):  # 10 transitions per round trip of the whole batch
        des.fire("beta1", True, 2.0 * k)
        des.fire("beta3", True, 2.0 * k + 1.0)
    assert len(des.log) == 4
    assert [t.time for t in des.log] == [9.0] * 4  # the newest four
    assert des.transitions.shape == (3, 2) and (des.transitions == 10).all()


def test_moves_and_shield():
    plant, sup = follower_des()
    des = SupervisedDES(plant, sup, FOLLOWER_BEHAVIOURS, 2)
    des.fire("gamma2", True)
    assert des.moves(0) == {"gamma3"}
    assert not des.shield_mask().any()
    des.fire("beta1", [True, False])
    assert des.names()[0] == "O3F2" and des.moves(0) == {"gamma3", "beta5"}
    np.testing.assert_array_equal(des.shield_mask(), [True, False])
    np.testing.assert_array_equal(des.move_enabled("gamma3"), [True, True])
    assert goal_automaton().active("G2") == ("alpha1", "alpha3")


def test_unknown_event_is_named():
    plant, sup = follower_des()
    des = SupervisedDES(plant, sup, FOLLOWER_BEHAVIOURS, 1)
    with pytest.raises(ValueError, match="unknown event 'gamma9'"):
        des.fire("gamma9")
