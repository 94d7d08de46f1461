"""Worlds: circular obstacles and wall segments, loaded from the map files in ``maps/``.

A map file is JSON with ``bounds`` ([xmin, xmax, ymin, ymax] [m] or null for an
unbounded plane), ``walls`` (segments [x1, y1, x2, y2]), ``circles`` ([x, y, r]),
``start`` (the leader's pose), ``goal`` ([x, y] or null), ``route`` (waypoints for the
``route`` leader), ``default_leader``, ``default_formation`` and, for seeded random
worlds, ``random_circles`` ({count, r_min, r_max, keep_clear: [x, y, radius], min_gap}).
Wall geometry is shared by every world of a batch; circles are per world (the
``obstacles`` map draws them anew each episode).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAPS", "WorldMap", "load_map"]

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
    random_circles: dict[str, float | list[float]] | None = field(default=None)

    @property
    def n_circles(self) -> int:
        """Circles per world: the fixed ones plus the random ones."""
        extra = int(self.random_circles["count"]) if self.random_circles else 0  # type: ignore[arg-type]
        return len(self.circles) + extra

    def sample_circles(self, rng: np.random.Generator, max_tries: int = 1000) -> NDArray:
        """Circles of one episode: the fixed ones, then the seeded random ones.

        Random circles are drawn uniformly inside the bounds, kept out of the
        ``keep_clear`` disc and ``min_gap`` apart from walls and each other.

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
        xmin, xmax, ymin, ymax = self.bounds
        cx, cy, cr = (float(v) for v in spec["keep_clear"])  # type: ignore[union-attr]
        gap = float(spec["min_gap"])  # type: ignore[arg-type]
        placed = [tuple(c) for c in self.circles]
        for _ in range(int(spec["count"])):  # type: ignore[arg-type]
            for _try in range(max_tries):
                r = rng.uniform(float(spec["r_min"]), float(spec["r_max"]))  # type: ignore[arg-type]
                x = rng.uniform(xmin + r + gap, xmax - r - gap)
                y = rng.uniform(ymin + r + gap, ymax - r - gap)
                if np.hypot(x - cx, y - cy) < cr + r:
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


def load_map(name: str) -> WorldMap:
    """Load a shipped map by name.

    Args:
        name: One of :data:`MAPS`.

    Raises:
        ValueError: unknown map name.
    """
    if name not in MAPS:
        raise ValueError(f"FormationConfig.scenario must be one of {MAPS}, got {name!r}")
    raw = json.loads(resources.files("formation_env").joinpath(f"maps/{name}.json").read_text())
    bounds = tuple(float(b) for b in raw["bounds"]) if raw["bounds"] is not None else None
    if raw.get("random_circles") and bounds is None:
        raise ValueError(f"map {name!r}: random_circles need bounds")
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
    )
