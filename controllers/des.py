"""Discrete event systems with supervisory control (thesis Sec. 5.4).

An :class:`Automaton` is a deterministic finite automaton whose events are split into
controllable (Σ_c, the supervisor may disable them) and uncontrollable ones (sensed:
an obstacle appears, the leader is lost). :func:`parallel` builds the synchronous
product (shared events move both components, private events interleave); the leader
is ``O ∥ G`` and a follower ``O ∥ F``.

A :class:`Supervisor` maps each composed state to enable (1), disable (0) or don't
care (x) for every controllable event (Tables 5.1–5.2). :class:`SupervisedDES` runs a
batch of robots through one composed automaton: it accepts the uncontrollable events
of each step, fires the enabled controllable ones, records every state change in a
transition log and names the behaviour bound to each state. It can also act as a
safety shield around any policy (:meth:`SupervisedDES.shield`): in the states where
the supervisor enables an obstacle or wall event, the policy's action is replaced by
the expert's.

Event and state names follow the thesis: ``O1`` explore, ``O2`` wall following,
``O3`` obstacle avoidance; ``beta1`` detect obstacle, ``beta2`` detect wall, ``beta3``
detect free space, ``beta4*`` move(wallFollow), ``beta5*`` move(obstacleAvoidance);
``G1`` stationary, ``G2`` goal navigation, ``alpha1`` goal reached, ``alpha2*`` goal
computed, ``alpha3*`` move(to goal); ``F1`` stationary, ``F2`` formation control,
``gamma1`` leader lost, ``gamma2`` leader detected, ``gamma3*`` keep formation.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "FOLLOWER_BEHAVIOURS",
    "FOLLOWER_TABLE",
    "LEADER_BEHAVIOURS",
    "LEADER_TABLE",
    "Automaton",
    "SupervisedDES",
    "Supervisor",
    "Transition",
    "follower_des",
    "formation_automaton",
    "goal_automaton",
    "leader_des",
    "obstacle_automaton",
    "parallel",
]


@dataclass(frozen=True)
class Automaton:
    """A deterministic finite automaton with controllable events.

    Attributes:
        name: Name (for messages).
        states: State names; the first is the initial state unless ``initial`` is given.
        events: Event names.
        controllable: The controllable events Σ_c ⊆ events.
        transitions: ``(state, event) → next state``.
        initial: Initial state.
    """

    name: str
    states: tuple[str, ...]
    events: tuple[str, ...]
    controllable: frozenset[str]
    transitions: Mapping[tuple[str, str], str]
    initial: str = ""

    def __post_init__(self) -> None:
        if not self.initial:
            object.__setattr__(self, "initial", self.states[0])
        if self.initial not in self.states:
            raise ValueError(f"Automaton {self.name!r}: initial state {self.initial!r} unknown")
        extra = set(self.controllable) - set(self.events)
        if extra:
            raise ValueError(
                f"Automaton {self.name!r}: controllable events {sorted(extra)} unknown"
            )
        for (q, e), q2 in self.transitions.items():
            if q not in self.states or q2 not in self.states or e not in self.events:
                raise ValueError(
                    f"Automaton {self.name!r}: transition {q!r} -{e!r}-> {q2!r} uses an unknown "
                    "state or event"
                )

    def step(self, state: str, event: str) -> str | None:
        """The successor of ``state`` under ``event``, or None when undefined."""
        return self.transitions.get((state, event))

    def active(self, state: str) -> tuple[str, ...]:
        """Events defined at ``state``."""
        return tuple(e for e in self.events if (state, e) in self.transitions)


def parallel(a: Automaton, b: Automaton, sep: str = "") -> Automaton:
    """Parallel (synchronous) composition ``a ∥ b``.

    States are pairs, named ``qa + sep + qb``; a shared event occurs only when both
    components can take it, a private event moves its own component alone.

    Args:
        a, b: The components.
        sep: Separator of the composed state names.

    Returns:
        The composition (only states reachable from the initial pair are kept).
    """
    shared = set(a.events) & set(b.events)
    events = tuple(dict.fromkeys(a.events + b.events))
    names: dict[tuple[str, str], str] = {}
    trans: dict[tuple[str, str], str] = {}
    start = (a.initial, b.initial)
    frontier = [start]
    names[start] = a.initial + sep + b.initial
    while frontier:  # breadth over at most |Qa|·|Qb| pairs
        qa, qb = frontier.pop(0)
        for e in events:
            if e in shared:
                na, nb = a.step(qa, e), b.step(qb, e)
                if na is None or nb is None:
                    continue
            elif e in a.events:
                na, nb = a.step(qa, e), qb
                if na is None:
                    continue
            else:
                na, nb = qa, b.step(qb, e)
                if nb is None:
                    continue
            nxt = (na, nb)
            if nxt not in names:
                names[nxt] = na + sep + nb
                frontier.append(nxt)
            trans[(names[(qa, qb)], e)] = names[nxt]
    order = sorted(names, key=lambda p: (a.states.index(p[0]), b.states.index(p[1])))
    return Automaton(
        name=f"{a.name}||{b.name}",
        states=tuple(names[p] for p in order),
        events=events,
        controllable=a.controllable | b.controllable,
        transitions=trans,
        initial=names[start],
    )


def obstacle_automaton() -> Automaton:
    """The obstacle / wall automaton O (Sec. 5.4, Fig. 5.6 A)."""
    return Automaton(
        name="O",
        states=("O1", "O2", "O3"),
        events=("beta1", "beta2", "beta3", "beta4", "beta5"),
        controllable=frozenset({"beta4", "beta5"}),
        transitions={
            ("O1", "beta1"): "O3",
            ("O1", "beta2"): "O2",
            ("O2", "beta1"): "O3",  # obstacles take precedence over walls
            ("O2", "beta3"): "O1",
            ("O3", "beta3"): "O1",
            ("O2", "beta4"): "O2",
            ("O3", "beta5"): "O3",
        },
    )


def goal_automaton() -> Automaton:
    """The goal-navigation automaton G (Sec. 5.4, Fig. 5.6 B)."""
    return Automaton(
        name="G",
        states=("G1", "G2"),
        events=("alpha1", "alpha2", "alpha3"),
        controllable=frozenset({"alpha2", "alpha3"}),
        transitions={("G1", "alpha2"): "G2", ("G2", "alpha1"): "G1", ("G2", "alpha3"): "G2"},
    )


def formation_automaton() -> Automaton:
    """The formation automaton F (Sec. 5.4, Fig. 5.6 C)."""
    return Automaton(
        name="F",
        states=("F1", "F2"),
        events=("gamma1", "gamma2", "gamma3"),
        controllable=frozenset({"gamma3"}),
        transitions={("F1", "gamma2"): "F2", ("F2", "gamma1"): "F1", ("F2", "gamma3"): "F2"},
    )


def _table(events: tuple[str, ...], rows: Mapping[str, str]) -> dict[str, dict[str, bool | None]]:
    code = {"1": True, "0": False, "x": None}
    return {q: {e: code[c] for e, c in zip(events, s)} for q, s in rows.items()}


#: Table 5.1, Σ_c = (α2, α3, β4, β5): 1 enable, 0 disable, x don't care.
LEADER_TABLE = _table(
    ("alpha2", "alpha3", "beta4", "beta5"),
    {
        "O1G1": "xxxx",
        "O1G2": "xxxx",
        "O2G1": "0x1x",
        "O2G2": "x01x",
        "O3G1": "0xx1",
        "O3G2": "x1x1",
    },
)
#: Table 5.2, Σ_c = (γ3, β4, β5).
FOLLOWER_TABLE = _table(
    ("gamma3", "beta4", "beta5"),
    {"O1F1": "xxx", "O1F2": "1xx", "O2F1": "x1x", "O2F2": "11x", "O3F1": "xx1", "O3F2": "1x1"},
)
#: Behaviour bound to each leader state (Sec. 5.4.1).
LEADER_BEHAVIOURS = {
    "O1G1": "stationary",
    "O1G2": "goal_navigation",
    "O2G1": "wall_following",
    "O2G2": "wall_following",  # α3 disabled: degenerates to wall following only
    "O3G1": "reactive_avoidance",
    "O3G2": "goal_obstacle_avoidance",
}
#: Behaviour bound to each follower state (Sec. 5.4.2).
FOLLOWER_BEHAVIOURS = {
    "O1F1": "stationary",
    "O1F2": "formation_keeping",
    "O2F1": "wall_following",
    "O2F2": "wall_following_formation",
    "O3F1": "reactive_avoidance",
    "O3F2": "obstacle_avoidance_formation",
}


@dataclass(frozen=True)
class Supervisor:
    """Enable/disable decisions for the controllable events of each state.

    Attributes:
        plant: The composed automaton it supervises.
        table: ``state → {controllable event: True (1) | False (0) | None (x)}``.
    """

    plant: Automaton
    table: Mapping[str, Mapping[str, bool | None]]

    def __post_init__(self) -> None:
        missing = set(self.plant.states) - set(self.table)
        if missing:
            raise ValueError(f"Supervisor table lacks the states {sorted(missing)}")

    def decision(self, state: str, event: str) -> bool | None:
        """The table entry: True enable, False disable, None don't care."""
        return self.table[state].get(event)

    def allows(self, state: str, event: str) -> bool:
        """Whether ``event`` may occur at ``state`` (uncontrollable events always may)."""
        if event not in self.plant.controllable:
            return True
        return self.decision(state, event) is not False

    def enabled(self, state: str) -> frozenset[str]:
        """Controllable events the supervisor actively enables (table value 1) at ``state``."""
        return frozenset(e for e, v in self.table[state].items() if v is True)


def leader_des() -> tuple[Automaton, Supervisor]:
    """The leader's plant ``O ∥ G`` and its supervisor (Table 5.1)."""
    plant = parallel(obstacle_automaton(), goal_automaton())
    return plant, Supervisor(plant, LEADER_TABLE)


def follower_des() -> tuple[Automaton, Supervisor]:
    """A follower's plant ``O ∥ F`` and its supervisor (Table 5.2)."""
    plant = parallel(obstacle_automaton(), formation_automaton())
    return plant, Supervisor(plant, FOLLOWER_TABLE)


@dataclass(frozen=True)
class Transition:
    """One logged state change.

    Attributes:
        time: Time of the event [s].
        unit: Index of the robot (row of the batch).
        source: State before.
        event: The event that fired.
        target: State after.
    """

    time: float
    unit: int
    source: str
    event: str
    target: str


@dataclass
class SupervisedDES:
    """A batch of robots, each running the same supervised automaton.

    Args:
        plant: Composed automaton.
        supervisor: Its supervisor.
        behaviours: Behaviour name of each state.
        n: Number of robots in the batch.

    Attributes:
        state: Current state of each robot, length n.
        log: Every state change, in order.
    """

    plant: Automaton
    supervisor: Supervisor
    behaviours: Mapping[str, str]
    n: int
    state: list[str] = field(init=False)
    log: list[Transition] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.state = [self.plant.initial] * self.n

    def reset(self, units: Iterable[int] | None = None) -> None:
        """Return the given robots (all by default) to the initial state; keeps the log."""
        for u in range(self.n) if units is None else units:
            self.state[int(u)] = self.plant.initial

    def fire(self, unit: int, event: str, time: float = 0.0) -> bool:
        """Try one event on one robot; returns whether it occurred.

        An event occurs when it is defined at the current state and the supervisor
        allows it. State changes are appended to :attr:`log`.
        """
        q = self.state[unit]
        nxt = self.plant.step(q, event)
        if nxt is None or not self.supervisor.allows(q, event):
            return False
        if nxt != q:
            self.log.append(Transition(time, unit, q, event, nxt))
            self.state[unit] = nxt
        return True

    def update(self, unit: int, events: Iterable[str], time: float = 0.0) -> str:
        """Fire the sensed events of one robot in order; returns its new state."""
        for e in events:
            self.fire(unit, e, time)
        return self.state[unit]

    def behaviour(self, unit: int) -> str:
        """The behaviour bound to a robot's current state."""
        return self.behaviours[self.state[unit]]

    def moves(self, unit: int) -> frozenset[str]:
        """The controllable move events enabled now (the self-loops the state may take)."""
        q = self.state[unit]
        return frozenset(
            e
            for e in self.plant.controllable
            if self.plant.step(q, e) == q and self.supervisor.allows(q, e)
        )

    def shield(
        self, unit: int, policy_action: ArrayLike, expert_action: ArrayLike, enabled: bool = True
    ) -> NDArray:
        """Safety shield: the expert's action in obstacle/wall states, else the policy's.

        Args:
            unit: Robot index.
            policy_action: Action of any policy (a learned one), shape (2,).
            expert_action: The expert's action for the same step, shape (2,).
            enabled: Switch (:class:`~controllers.navigation.follower.ShieldedPolicy` ``enabled``).

        Returns:
            The action to apply, shape (2,).
        """
        if enabled and ({"beta4", "beta5"} & self.moves(unit)):
            return np.asarray(expert_action, dtype=float).copy()
        return np.asarray(policy_action, dtype=float).copy()

    def transitions_per_minute(self, duration: float, unit: int | None = None) -> float:
        """State changes per minute over ``duration`` [s] (of one robot, or averaged)."""
        if duration <= 0:
            return 0.0
        count = sum(1 for t in self.log if unit is None or t.unit == unit)
        per = count if unit is not None else count / max(self.n, 1)
        return 60.0 * per / duration
