"""Automata composition, the supervisors of thesis Sec. 5.4 and the transition log."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.des import (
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
    from controllers.des import LEADER_BEHAVIOURS

    des = SupervisedDES(plant, sup, LEADER_BEHAVIOURS, 2)
    assert des.fire(0, "beta1", 1.0)  # O1G1 -> O3G1
    assert not des.fire(0, "alpha2", 1.1)  # disabled in O3G1 (Table 5.1)
    assert des.behaviour(0) == "reactive_avoidance"
    assert des.fire(0, "beta3", 2.0)
    assert des.fire(0, "alpha2", 2.1)
    assert des.state == ["O1G2", "O1G1"]
    assert [(t.source, t.event, t.target) for t in des.log] == [
        ("O1G1", "beta1", "O3G1"),
        ("O3G1", "beta3", "O1G1"),
        ("O1G1", "alpha2", "O1G2"),
    ]
    assert des.fire(0, "alpha3")  # self-loop: allowed, not a state change
    assert len(des.log) == 3
    assert des.transitions_per_minute(60.0, unit=0) == 3.0


def test_moves_and_shield():
    plant, sup = follower_des()
    des = SupervisedDES(plant, sup, FOLLOWER_BEHAVIOURS, 1)
    des.update(0, ["gamma2"])
    assert des.moves(0) == {"gamma3"}
    np.testing.assert_array_equal(des.shield(0, [1.0, 0.0], [0.0, 1.0]), [1.0, 0.0])
    des.update(0, ["beta1"])
    assert des.state[0] == "O3F2" and des.moves(0) == {"gamma3", "beta5"}
    np.testing.assert_array_equal(des.shield(0, [1.0, 0.0], [0.0, 1.0]), [0.0, 1.0])
    np.testing.assert_array_equal(des.shield(0, [1.0, 0.0], [0.0, 1.0], enabled=False), [1.0, 0.0])
    assert goal_automaton().active("G2") == ("alpha1", "alpha3")
