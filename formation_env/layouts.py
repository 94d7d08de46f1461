"""Procedural office layouts: a seeded family of offices, connected by construction.

``office_layout(seed)`` draws one office (``load_map("office_random:<seed>")`` and
``FormationConfig(scenario="office_random:<seed>")`` reach it by name):

* a rectangle 18–22 m wide, a hallway 4.5–6 m tall across it, a row of 2–4 rooms
  above it and one below (each at least 4 m wide, 3.5–5 m deep);
* one door (1.5–1.8 m wide) from every room to the hallway; in some rooms a second door
  to a neighbour of the same row, and some rooms have only that one (the neighbour then
  keeps its hallway door);
* furniture: circles of radius 0.3–0.5 m, 0–2 per room and 1–3 in the hallway, each at
  least :data:`FURNITURE_CLEARANCE` from every wall, door jamb and other circle, and
  out of keep-clear discs at the doors, the start and the goal;
* the leader starts in the hallway's west end heading east; the goal is in a room of
  the east half; the route (for ``leader="route"`` and the start's fallback) runs
  through the door centres along the shortest room path.

Why every layout is connected: the room graph (rooms as nodes, doors as edges) is
connected by the door rules above, and :func:`office_layout` checks it with networkx
(:func:`room_graph`). Inside a room, every circle is an island: at least
:data:`FURNITURE_CLEARANCE` (two robot diameters) from the walls and from every other
circle, so the free space of a room minus its circles stays connected and every door
stays reachable. ``rooms`` and ``doors`` annotate the map as on the shipped ``office``.
"""

from __future__ import annotations

import itertools
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation_env.world import WorldMap

__all__ = [
    "DOOR_CLEAR",
    "FAMILY",
    "FURNITURE_CLEARANCE",
    "office_layout",
    "room_graph",
]

#: Name of the family: ``scenario="office_random:<seed>"``.
FAMILY = "office_random"
#: Smallest gap between a circle and any wall or other circle [m] (two robot diameters).
FURNITURE_CLEARANCE = 1.2
#: No furniture within this distance of a door's centre [m].
DOOR_CLEAR = 2.0
#: No furniture within these distances of the start and of the goal [m].
START_CLEAR, GOAL_CLEAR = 3.5, 2.0
_SALT = 0x0FF1CE  # so that layout s and episode seed s draw unrelated numbers
_MIN_ROOM = 4.0  # [m]
_EPISODE_STEPS = 1500


def _partition(rng: np.random.Generator, width: float) -> NDArray:
    """Partition x-coordinates of a row 0..width into rooms at least _MIN_ROOM wide."""
    most = int(min(4, width // _MIN_ROOM))
    k = int(rng.integers(2, most + 1))
    widths = _MIN_ROOM + (width - k * _MIN_ROOM) * rng.dirichlet(np.ones(k))
    return np.round(np.concatenate([[0.0], np.cumsum(widths)]), 2)


def _wall_with_doors(
    a: float, b: float, fixed: float, doors: list[tuple[float, float]], horizontal: bool
) -> list[list[float]]:
    """Segments of the wall a..b (at y = fixed, or x = fixed) minus door gaps (lo, hi)."""
    out, cur = [], a
    for lo, hi in sorted(doors):
        if lo > cur:
            out.append((cur, lo))
        cur = hi
    if cur < b:
        out.append((cur, b))
    if horizontal:
        return [[u, fixed, v, fixed] for u, v in out]
    return [[fixed, u, fixed, v] for u, v in out]


def _door(rng: np.random.Generator, lo: float, hi: float) -> tuple[float, float]:
    """A door (gap lo..hi) in a wall stretch lo..hi, 0.5 m from its ends."""
    w = float(rng.uniform(1.5, 1.8))
    c = float(rng.uniform(lo + 0.5 + w / 2, hi - 0.5 - w / 2))
    return round(c - w / 2, 2), round(c + w / 2, 2)


def room_graph(rooms: dict[str, tuple[float, float, float, float]], doors: NDArray) -> Any:
    """The rooms as nodes and the doors as edges (networkx ``Graph``).

    A door joins the two rooms that hold the points 0.3 m to either side of its centre.

    Raises:
        ValueError: a door does not lie between two rooms.
    """
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(rooms)
    for k, (x1, y1, x2, y2) in enumerate(doors):
        mid = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
        normal = np.array([-(y2 - y1), x2 - x1]) / np.hypot(x2 - x1, y2 - y1)
        sides = []
        for p in (mid + 0.3 * normal, mid - 0.3 * normal):
            inside = [n for n, (a, b, c, d) in rooms.items() if a < p[0] < b and c < p[1] < d]
            if len(inside) != 1:
                raise ValueError(f"door {k} {doors[k].tolist()} does not join two rooms")
            sides.append(inside[0])
        g.add_edge(sides[0], sides[1], door=k)
    return g


@lru_cache(maxsize=64)
def _draw(seed: int) -> dict[str, Any]:
    rng = np.random.default_rng([seed, _SALT])
    W = float(np.round(rng.uniform(18.0, 22.0), 1))
    dl, hh, du = (
        float(np.round(rng.uniform(lo, hi), 1)) for lo, hi in ((3.5, 5.0), (4.5, 6.0), (3.5, 5.0))
    )
    H = dl + hh + du
    y_lo, y_hi = dl, dl + hh  # the hallway's walls
    rooms: dict[str, tuple[float, float, float, float]] = {"hallway": (0.0, W, y_lo, y_hi)}
    walls: list[list[float]] = [[0, 0, W, 0], [W, 0, W, H], [W, H, 0, H], [0, H, 0, 0]]
    doors: list[list[float]] = []
    for row, (ya, yb, y_wall) in {"lower": (0.0, y_lo, y_lo), "upper": (y_hi, H, y_hi)}.items():
        xs = _partition(rng, W)
        k = len(xs) - 1
        names = [f"{row}_{i}" for i in range(k)]
        for i, n in enumerate(names):
            rooms[n] = (float(xs[i]), float(xs[i + 1]), ya, yb)
        inner = rng.random(k - 1) < 0.35  # a door between rooms i and i + 1
        hall = np.ones(k, dtype=bool)  # a door to the hallway
        locked = np.zeros(k, dtype=bool)  # keeps its hallway door: a neighbour needs it
        for i in range(k):  # a room with an inner door may rely on it alone
            partners = [j for j in (i - 1, i + 1) if 0 <= j < k and inner[min(i, j)] and hall[j]]
            if partners and not locked[i] and rng.random() < 0.3:
                hall[i] = False
                locked[partners[0]] = True
        gaps = []
        for i in range(k):
            if hall[i]:
                lo, hi = _door(rng, xs[i], xs[i + 1])
                gaps.append((lo, hi))
                doors.append([lo, y_wall, hi, y_wall])
        walls += _wall_with_doors(0.0, W, y_wall, gaps, horizontal=True)
        for i in range(1, k):
            x = float(xs[i])
            gap = [_door(rng, ya, yb)] if inner[i - 1] else []
            walls += _wall_with_doors(ya, yb, x, gap, horizontal=False)
            if gap:
                doors.append([x, gap[0][0], x, gap[0][1]])
    start = np.array([3.5, (y_lo + y_hi) / 2, 0.0])
    east = [n for n, r in rooms.items() if n != "hallway" and (r[0] + r[1]) / 2 > W / 2]
    goal_room = east[int(rng.integers(len(east)))]
    gx0, gx1, gy0, gy1 = rooms[goal_room]
    goal = np.array([rng.uniform(gx0 + 1.8, gx1 - 1.8), rng.uniform(gy0 + 1.5, gy1 - 1.5)])
    goal = np.round(goal, 2)
    return {
        "W": W,
        "H": H,
        "walls": np.array(walls, float),
        "doors": np.array(doors, float),
        "rooms": rooms,
        "start": start,
        "goal": goal,
        "goal_room": goal_room,
        "circles": _furniture(
            rng, rooms, np.array(walls, float), np.array(doors, float), start, goal
        ),
    }


def _furniture(
    rng: np.random.Generator,
    rooms: dict[str, tuple[float, float, float, float]],
    walls: NDArray,
    doors: NDArray,
    start: NDArray,
    goal: NDArray,
) -> NDArray:
    """Circles [x, y, r] placed by rejection, each an island (see the module docstring)."""
    from formation_env.geometry import segment_distance

    mids = (doors[:, :2] + doors[:, 2:]) / 2
    placed: list[tuple[float, float, float]] = []
    for name, (x0, x1, y0, y1) in rooms.items():
        count = int(rng.integers(1, 4)) if name == "hallway" else int(rng.integers(0, 3))
        for _ in range(count):
            for _try in range(50):  # rejection sampling; a room may end with fewer
                r = round(float(rng.uniform(0.3, 0.5)), 2)
                m = r + FURNITURE_CLEARANCE
                if x1 - x0 <= 2 * m + 0.02 or y1 - y0 <= 2 * m + 0.02:
                    break
                xy = [
                    rng.uniform(x0 + m + 0.01, x1 - m - 0.01),
                    rng.uniform(y0 + m + 0.01, y1 - m - 0.01),
                ]
                p = np.round(np.array(xy), 2)  # as stored: the checks hold for it
                if np.min(segment_distance(p, walls)) < m:
                    continue
                if len(mids) and np.min(np.hypot(*(mids - p).T)) < DOOR_CLEAR + r:
                    continue
                if np.hypot(*(p - start[:2])) < START_CLEAR + r:
                    continue
                if np.hypot(*(p - goal)) < GOAL_CLEAR + r:
                    continue
                if any(
                    np.hypot(p[0] - a, p[1] - b) < r + c + FURNITURE_CLEARANCE for a, b, c in placed
                ):
                    continue
                placed.append((float(p[0]), float(p[1]), r))
                break
    return np.array(placed, dtype=float).reshape(-1, 3)


def office_layout(seed: int) -> WorldMap:
    """The office of layout ``seed`` (the same seed, the same office).

    Args:
        seed: An int >= 0.

    Returns:
        A :class:`~formation_env.world.WorldMap` named ``"office_random:<seed>"`` with
        walls, furniture circles, ``rooms``, ``doors``, start, goal and a route; its
        default leader is ``des`` and its default formation ``wedge``.

    Raises:
        ValueError: ``seed`` is not an int >= 0.
    """
    import networkx as nx

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"office layout seed must be an int >= 0, got {seed!r}")
    lay = _draw(int(seed))
    g = room_graph(lay["rooms"], lay["doors"])
    if not nx.is_connected(g):  # by construction never; checked all the same
        raise RuntimeError(
            f"office layout {seed} is not connected: {list(nx.connected_components(g))}"
        )
    path = nx.shortest_path(g, "hallway", lay["goal_room"])
    route = []
    for a, b in itertools.pairwise(path):
        x1, y1, x2, y2 = lay["doors"][g.edges[a, b]["door"]]
        mid = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
        normal = np.array([-(y2 - y1), x2 - x1]) / np.hypot(x2 - x1, y2 - y1)
        ra = lay["rooms"][a]
        centre_a = np.array([(ra[0] + ra[1]) / 2, (ra[2] + ra[3]) / 2])
        toward_a = normal if np.dot(centre_a - mid, normal) > 0 else -normal
        route += [mid + 1.0 * toward_a, mid - 1.0 * toward_a]
    route.append(lay["goal"])
    return WorldMap(
        name=f"{FAMILY}:{int(seed)}",
        bounds=(0.0, lay["W"], 0.0, lay["H"]),
        segments=lay["walls"].copy(),
        circles=lay["circles"].copy(),
        start=lay["start"].copy(),
        goal=lay["goal"].copy(),
        route=np.round(np.array(route, dtype=float), 2).reshape(-1, 2),
        default_leader="des",
        default_formation="wedge",
        default_max_cycles=_EPISODE_STEPS,
        rooms=dict(lay["rooms"]),
        doors=lay["doors"].copy(),
    )
