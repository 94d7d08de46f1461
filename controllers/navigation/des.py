"""Discrete event systems with supervisory control (thesis Sec. 5.4).

An :class:`Automaton` is a deterministic finite automaton whose events are split into
controllable (Σ_c, the supervisor may disable them) and uncontrollable ones (sensed:
an obstacle appears, the leader is lost). :func:`parallel` builds the synchronous
product (shared events move both components, private events interleave); the leader
is ``O ∥ G`` and a follower ``O ∥ F``.

A :class:`Supervisor` maps each composed state to enable (1), disable (0) or don't
care (x) for every controllable event (Tables 5.1–5.2). :class:`SupervisedDES` runs a
batch of robots through one composed automaton, compiled into integer tables so that
one call fires an event for every robot of every world: it takes the uncontrollable
events of each step, fires the enabled controllable ones, counts transitions and short
visits (chattering), keeps a bounded log of the newest state changes and names the
behaviour bound to each state. Its :meth:`SupervisedDES.shield_mask` marks the robots
whose state enables an obstacle or wall move: there a safety shield hands control to
the expert (:class:`~controllers.navigation.follower.ShieldedPolicy`).

Event and state names follow the thesis: ``O1`` explore, ``O2`` wall following,
``O3`` obstacle avoidance; ``beta1`` detect obstacle, ``beta2`` detect wall, ``beta3``
detect free space, ``beta4*`` move(wallFollow), ``beta5*`` move(obstacleAvoidance);
``G1`` stationary, ``G2`` goal navigation, ``alpha1`` goal reached, ``alpha2*`` goal
computed, ``alpha3*`` move(to goal); ``F1`` stationary, ``F2`` formation control,
``gamma1`` leader lost, ``gamma2`` leader detected, ``gamma3*`` keep formation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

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
        unit: Flat index of the robot in the batch.
        source: State before.
        event: The event that fired.
        target: State after.
    """

    time: float
    unit: int
    source: str
    event: str
    target: str


class SupervisedDES:
    """A batch of robots, each running the same supervised automaton, as integer arrays.

    The composed automaton and its supervisor are compiled once into tables over
    (state, event): the successor (−1 where undefined), whether the supervisor allows
    the event (uncontrollable events always), and whether it is an enabled controllable
    self-loop (a "move" the behaviour may take). Firing an event is then three array
    look-ups for the whole batch, whatever its size.

    Args:
        plant: Composed automaton.
        supervisor: Its supervisor.
        behaviours: Behaviour name of each state.
        shape: Leading shape of the batch, e.g. ``(B, N)`` (an int for a flat batch).
        log_size: Transitions kept in the log, the newest (a ring: memory is bounded).
        short_visit: A visit of a state shorter than this counts in
            :attr:`short_visits` (chattering) [s].

    Attributes:
        state: Current state code of each robot, shape ``shape`` (index into ``states``).
        entered: Time each robot entered its current state [s].
        transitions: State changes of each robot since its reset.
        short_visits: Visits shorter than ``short_visit`` of each robot since its reset.
    """

    def __init__(
        self,
        plant: Automaton,
        supervisor: Supervisor,
        behaviours: Mapping[str, str],
        shape: int | tuple[int, ...],
        *,
        log_size: int = 4096,
        short_visit: float = 0.5,
    ) -> None:
        if not isinstance(log_size, int) or log_size < 1:
            raise ValueError(f"SupervisedDES.log_size must be an int >= 1, got {log_size!r}")
        self.plant, self.supervisor = plant, supervisor
        self.states: tuple[str, ...] = plant.states
        self.events: tuple[str, ...] = plant.events
        Q, E = len(self.states), len(self.events)
        self._next = np.full((Q, E), -1, dtype=np.int64)
        self._allowed = np.ones((Q, E), dtype=bool)
        self._move = np.zeros((Q, E), dtype=bool)
        for i, q in enumerate(self.states):
            for j, e in enumerate(self.events):
                nxt = plant.step(q, e)
                if nxt is not None:
                    self._next[i, j] = self.states.index(nxt)
                self._allowed[i, j] = supervisor.allows(q, e)
                self._move[i, j] = e in plant.controllable and nxt == q and self._allowed[i, j]
        # per event: the state each state moves to where the event occurs, else -1
        self._occurs = [
            np.ascontiguousarray(np.where(self._allowed[:, j], self._next[:, j], -1))
            for j in range(E)
        ]
        self._event_codes = {e: j for j, e in enumerate(self.events)}
        self.behaviour_names: tuple[str, ...] = tuple(dict.fromkeys(behaviours.values()))
        self._behaviour = np.array(
            [self.behaviour_names.index(behaviours[q]) for q in self.states], dtype=np.int64
        )
        self.short_visit = float(short_visit)
        self.shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.initial = self.states.index(plant.initial)
        self.state = np.full(self.shape, self.initial, dtype=np.int64)
        self.entered = np.zeros(self.shape)
        self.transitions = np.zeros(self.shape, dtype=np.int64)
        self.short_visits = np.zeros(self.shape, dtype=np.int64)
        self._log = np.zeros((log_size, 5))  # time, unit, source, event, target
        self._log_count = 0

    def code(self, name: str) -> int:
        """The code of a state name."""
        return self.states.index(name)

    def event_code(self, name: str) -> int:
        """The code of an event name."""
        if name not in self.events:
            raise ValueError(f"unknown event {name!r}; events are {self.events}")
        return self.events.index(name)

    def reset(self, mask: ArrayLike | None = None, time: ArrayLike = 0.0) -> None:
        """Return the robots where ``mask`` (all by default) to the initial state.

        Their counters restart; the log keeps its entries.
        """
        m = np.ones(self.shape, bool) if mask is None else np.broadcast_to(mask, self.shape)
        self.state[m] = self.initial
        self.entered[m] = np.broadcast_to(np.asarray(time, float), self.shape)[m]
        self.transitions[m] = 0
        self.short_visits[m] = 0

    def fire(self, event: str, where: ArrayLike = True, time: ArrayLike = 0.0) -> NDArray:
        """Try one event on the robots ``where``; returns where it occurred.

        An event occurs where it is defined at the current state and the supervisor
        allows it. State changes update the counters and the log.

        Args:
            event: Event name.
            where: Robots the event happens to, broadcastable to the batch shape.
            time: Time of the event [s], broadcastable to the batch shape.
        """
        e = self._event_codes.get(event) if isinstance(event, str) else None
        if e is None:
            e = self.event_code(event)  # raises, naming the events
        nxt = self._occurs[e][self.state]
        ok = nxt >= 0
        if where is not True:
            ok &= np.broadcast_to(np.asarray(where, bool), self.shape)
        change = ok & (nxt != self.state)
        if change.any():
            t = np.broadcast_to(np.asarray(time, float), self.shape)
            self.short_visits += change & (t - self.entered < self.short_visit)
            self.transitions += change
            self._record(np.flatnonzero(change), t.reshape(-1), e, nxt.reshape(-1))
            self.entered = np.where(change, t, self.entered)
            self.state = np.where(change, nxt, self.state)
        return ok

    def update(self, events: Sequence[tuple[str, ArrayLike]], time: ArrayLike = 0.0) -> NDArray:
        """Fire ``(event, where)`` pairs in order; returns the new states."""
        for event, where in events:
            self.fire(event, where, time)
        return self.state

    def _record(self, units: NDArray, time: NDArray, event: int, target: NDArray) -> None:
        src = self.state.reshape(-1)[units]
        rows = np.stack([time[units], units, src, np.full(len(units), event), target[units]], -1)
        L, n = len(self._log), len(rows)
        kept = rows[-L:]  # a batch larger than the ring keeps its newest L
        at = (self._log_count + n - len(kept) + np.arange(len(kept))) % L
        self._log[at] = kept
        self._log_count += n

    @property
    def log(self) -> list[Transition]:
        """The newest logged transitions (at most ``log_size``), oldest first."""
        L = len(self._log)
        n = min(self._log_count, L)
        start = (self._log_count - n) % L
        rows = self._log[(start + np.arange(n)) % L]
        return [
            Transition(
                float(t), int(u), self.states[int(s)], self.events[int(e)], self.states[int(q)]
            )
            for t, u, s, e, q in rows
        ]

    def behaviour_code(self) -> NDArray:
        """Index into :attr:`behaviour_names` of each robot's behaviour."""
        return self._behaviour[self.state]

    def behaviour(self, unit: int | tuple[int, ...]) -> str:
        """The behaviour bound to one robot's current state."""
        return self.behaviour_names[int(self._behaviour[self.state[unit]])]

    def names(self) -> NDArray:
        """Each robot's state name, an array of str of the batch shape."""
        return np.asarray(self.states, dtype=object)[self.state]

    def moves(self, unit: int | tuple[int, ...]) -> frozenset[str]:
        """The controllable move events enabled at one robot's state (its self-loops)."""
        row = self._move[int(self.state[unit])]
        return frozenset(e for e, m in zip(self.events, row) if m)

    def move_enabled(self, event: str) -> NDArray:
        """Where the self-loop ``event`` is enabled at the current state, batch shape."""
        return self._move[self.state, self.event_code(event)]

    def shield_mask(self) -> NDArray:
        """Robots whose state enables an obstacle or wall move (β4 or β5).

        There a safety shield hands control to the expert (:class:`ShieldedPolicy`).
        """
        return self.move_enabled("beta4") | self.move_enabled("beta5")

    def transitions_per_minute(self, duration: float, where: ArrayLike | None = None) -> float:
        """State changes per minute and robot over ``duration`` [s] (robots ``where``)."""
        if duration <= 0:
            return 0.0
        m = np.ones(self.shape, bool) if where is None else np.broadcast_to(where, self.shape)
        return 60.0 * float(self.transitions[m].mean()) / duration if m.any() else 0.0
