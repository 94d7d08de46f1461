"""Worlds: circular obstacles and wall segments, loaded from the map files in ``maps/``.

A map file is JSON with ``bounds`` ([xmin, xmax, ymin, ymax] [m] or null for an
unbounded plane), ``walls`` (segments [x1, y1, x2, y2]), ``circles`` ([x, y, r]),
``start`` (the leader's pose), ``goal`` ([x, y] or null), ``route`` (waypoints for the
``route`` leader), ``default_leader``, ``default_formation`` and, optionally:

- ``random_circles`` for seeded random worlds: ``{count, r_min, r_max, min_gap,
  keep_clear, region}``. ``keep_clear`` is one disc ``[x, y, radius]`` or a list of
  them that no circle may enter; ``region`` ([xmin, xmax, ymin, ymax], default: the
  bounds) is the rectangle that holds the circles.
- ``default_max_cycles``: the episode length when ``FormationConfig.max_cycles`` is
  None (default 1000 steps).
- Annotations for the metrics of ``baselines.navigation`` (the simulator ignores
  them): ``rooms`` (name → axis-aligned rectangle [xmin, xmax, ymin, ymax]),
  ``doors`` (one segment [x1, y1, x2, y2] across each doorway, jamb to jamb) and
  ``axis`` (a segment [x1, y1, x2, y2] along a corridor's centre line, pointing the
  way the leader drives).

Wall geometry is shared by every world of a batch; circles are per world (the
``obstacles`` map draws them anew each episode).

The shipped maps:

- ``open``: unbounded and empty.
- ``corridor``: 30 m × 4 m, the leader from x = 6 m to the goal at x = 27 m along the
  axis y = 2 m; no rooms or doors.
- ``office``: 20 m × 14 m, a hallway (y 4–10 m) between three rooms above and three
  below, joined by 1.6 m doors; start in the hallway's west end, goal in the
  upper-right room. Rooms ``upper_left``, ``upper_middle``, ``upper_right``,
  ``lower_left``, ``lower_middle``, ``lower_right``, ``hallway``; six doors.
- ``office_random:<seed>``: a procedural office of a seeded family (rooms, doors,
  furniture; :mod:`formation_env.layouts`), connected by construction.
- ``obstacles``: a walled 24 m × 24 m arena; the leader starts at the origin heading
  east (so a ``vc_wc`` circle, radius 6 m about (0, 6), stays inside), the goal (4, 13)
  lies behind 16 random circles drawn in x ∈ [-5, 9], y ∈ [2, 10], outside discs of
  4.5 m around the start and 3.5 m around the goal; open lanes pass the field on
  both sides.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAPS", "MAP_FAMILIES", "WorldMap", "check_map_name", "load_map"]

#: Map files shipped with the package.
MAPS: tuple[str, ...] = ("open", "obstacles", "corridor", "office")


@dataclass(frozen=True)
class WorldMap:
    """Static description of a world (one map file).

    Attributes:
        name: Map name.
        bounds: ``(xmin, xmax, ymin, ymax)`` [m], or None when unbounded.
        segments: Wall segments ``[x1, y1, x2, y2]``, shape (S, 4) [m].
        circles: Fixed circular obstacles ``[x, y, r]``, shape (K, 3) [m].
        start: Leader start pose ``[x, y, theta]``, shape (3,).
        goal: Goal position, shape (2,), or None.
        route: Waypoints for the ``route`` leader, shape (W, 2).
        default_leader: Leader policy used when the config names none.
        default_formation: Formation used when the config names none.
        random_circles: Parameters of per-episode random circles, or None.
        default_max_cycles: Episode length when the config gives none [steps].
        rooms: Named rooms, name → ``(xmin, xmax, ymin, ymax)`` [m] (metrics, and a
            feasible slot lies in its leader's room).
        doors: Segments across the doorways, shape (D, 4) [m] (metrics, and no
            feasible slot blocks one: :func:`formation_env.geometry.feasible_slots`).
        axis: Corridor centre line ``[x1, y1, x2, y2]``, shape (4,) [m], or None.
    """

    name: str
    bounds: tuple[float, float, float, float] | None
    segments: NDArray[np.float64]
    circles: NDArray[np.float64]
    start: NDArray[np.float64]
    goal: NDArray[np.float64] | None
    route: NDArray[np.float64]
    default_leader: str
    default_formation: str
    random_circles: dict[str, Any] | None = field(default=None)
    default_max_cycles: int = 1000
    rooms: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    doors: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))
    axis: NDArray[np.float64] | None = None

    @property
    def n_circles(self) -> int:
        """Circles per world: the fixed ones plus the random ones."""
        extra = int(self.random_circles["count"]) if self.random_circles else 0
        return len(self.circles) + extra

    def sample_circles(self, rng: np.random.Generator, max_tries: int = 1000) -> NDArray:
        """Circles of one episode: the fixed ones, then the seeded random ones.

        Random circles are drawn uniformly inside ``region`` (default: the bounds),
        kept out of every ``keep_clear`` disc, and ``min_gap`` apart from the bounds
        and each other.

        Args:
            rng: The episode's spawn generator.
            max_tries: Draws allowed per circle before giving up.

        Returns:
            Circles ``[x, y, r]``, shape (K, 3) [m].

        Raises:
            RuntimeError: a random circle could not be placed within ``max_tries``.
        """
        if not self.random_circles:
            return self.circles.copy()
        spec = self.random_circles
        assert self.bounds is not None  # checked when the map is loaded
        bx0, bx1, by0, by1 = self.bounds
        rx0, rx1, ry0, ry1 = (float(v) for v in spec.get("region", self.bounds))
        keep = np.array(spec["keep_clear"], dtype=float).reshape(-1, 3)
        gap = float(spec["min_gap"])
        placed = [tuple(c) for c in self.circles]
        for _ in range(int(spec["count"])):
            for _try in range(max_tries):
                r = rng.uniform(float(spec["r_min"]), float(spec["r_max"]))
                x = rng.uniform(max(rx0 + r, bx0 + r + gap), min(rx1 - r, bx1 - r - gap))
                y = rng.uniform(max(ry0 + r, by0 + r + gap), min(ry1 - r, by1 - r - gap))
                if np.any(np.hypot(x - keep[:, 0], y - keep[:, 1]) < keep[:, 2] + r):
                    continue
                if all(np.hypot(x - px, y - py) >= r + pr + gap for px, py, pr in placed):
                    placed.append((x, y, r))
                    break
            else:
                raise RuntimeError(
                    f"map {self.name!r}: could not place random circle {len(placed)} "
                    f"after {max_tries} tries; lower random_circles.count or min_gap"
                )
        return np.array(placed, dtype=float).reshape(-1, 3)


#: Procedural map families: ``"<family>:<seed>"`` names map ``seed`` of the family,
#: family → ``"module:function"`` of a function ``seed (int >= 0) -> WorldMap``.
MAP_FAMILIES: dict[str, str] = {"office_random": "formation_env.layouts:office_layout"}


def _family_seed(name: object) -> tuple[str, int] | None:
    """``(family, seed)`` of a ``"<family>:<seed>"`` name, else None."""
    if not isinstance(name, str) or name.count(":") != 1:
        return None
    family, _, seed = name.partition(":")
    if family not in MAP_FAMILIES or not seed.isdecimal() or not seed.isascii():
        return None
    return family, int(seed)


def check_map_name(name: object, field: str = "FormationConfig.scenario") -> None:
    """Raise ``ValueError`` unless ``name`` is a shipped map or ``"<family>:<seed>"``."""
    if (isinstance(name, str) and name in MAPS) or _family_seed(name) is not None:
        return
    families = ", ".join(f"'{f}:<seed>'" for f in MAP_FAMILIES)
    raise ValueError(
        f"{field} must be one of {MAPS} or a procedural map {families} (seed an int >= 0), "
        f"got {name!r}"
    )


def load_map(name: str) -> WorldMap:
    """Load a shipped map, or draw a procedural one, by name.

    Args:
        name: One of :data:`MAPS`, or ``"<family>:<seed>"`` with a family of
            :data:`MAP_FAMILIES` (``"office_random:7"``:
            :func:`formation_env.layouts.office_layout`).

    Raises:
        ValueError: unknown map name.
    """
    check_map_name(name)
    fam = _family_seed(name)
    if fam is not None:
        import importlib

        module, attr = MAP_FAMILIES[fam[0]].split(":")
        world: WorldMap = getattr(importlib.import_module(module), attr)(fam[1])
        return world
    raw = json.loads(resources.files("formation_env").joinpath(f"maps/{name}.json").read_text())
    bounds = tuple(float(b) for b in raw["bounds"]) if raw["bounds"] is not None else None
    if raw.get("random_circles") and bounds is None:
        raise ValueError(f"map {name!r}: random_circles need bounds")
    rooms = {str(k): tuple(float(v) for v in rect) for k, rect in raw.get("rooms", {}).items()}
    for room, rect in rooms.items():
        if len(rect) != 4 or not (rect[0] < rect[1] and rect[2] < rect[3]):
            raise ValueError(
                f"map {name!r}: room {room!r} must be [xmin, xmax, ymin, ymax] with "
                f"xmin < xmax and ymin < ymax, got {list(rect)}"
            )
    axis = raw.get("axis")
    return WorldMap(
        name=raw["name"],
        bounds=bounds,  # type: ignore[arg-type]
        segments=np.array(raw["walls"], dtype=float).reshape(-1, 4),
        circles=np.array(raw["circles"], dtype=float).reshape(-1, 3),
        start=np.array(raw["start"], dtype=float),
        goal=np.array(raw["goal"], dtype=float) if raw["goal"] is not None else None,
        route=np.array(raw.get("route", []), dtype=float).reshape(-1, 2),
        default_leader=raw["default_leader"],
        default_formation=raw["default_formation"],
        random_circles=raw.get("random_circles"),
        default_max_cycles=int(raw.get("default_max_cycles", 1000)),
        rooms=rooms,  # type: ignore[arg-type]
        doors=np.array(raw.get("doors", []), dtype=float).reshape(-1, 4),
        axis=None if axis is None else np.array(axis, dtype=float).reshape(4),
    )
