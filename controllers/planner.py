"""Path planning on the Voronoi decomposition of a map's free space (thesis Sec. 5.2).

The thesis plans the leader's sub-goals by a Voronoi decomposition of the office map
and A* over its graph. Here:

1. Points are sampled along every wall segment, every circle's boundary and the map's
   bounds (``sample_spacing`` apart).
2. ``scipy.spatial.Voronoi`` of those points: its finite ridges between points of
   *different* obstacles form the generalized Voronoi diagram, the set of points
   equidistant from the two nearest obstacles, i.e. the centre lines of corridors,
   doors and the gaps between circles.
3. Edges are pruned by clearance: an edge survives when every point along it (checked
   every ``check_step``) is at least ``clearance`` from every wall and circle.
4. Start and goal are joined to the graph nodes they can reach in a straight line
   with the same clearance; A* (networkx, Euclidean heuristic) finds the shortest path.
5. The node path is smoothed by greedy line-of-sight shortcuts (each kept segment is
   clearance-checked), giving the waypoints.

A start or goal closer than ``clearance`` to an obstacle, or no connection, raises
``ValueError`` naming the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.geometry import segment_distance

if TYPE_CHECKING:
    from formation_env.world import WorldMap

__all__ = ["PlannerConfig", "VoronoiPlanner", "clearance", "plan_path"]


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    """Settings of the Voronoi planner.

    Attributes:
        clearance: Minimal distance of the path from any wall or circle [m]; the robot's
            collision radius plus a margin.
        sample_spacing: Spacing of the boundary points fed to the Voronoi diagram [m].
        check_step: Spacing of the clearance checks along an edge [m].
        connect_radius: Start and goal connect to graph nodes within this distance [m].
    """

    clearance: float = 0.6  # [m]
    sample_spacing: float = 0.15  # [m]
    check_step: float = 0.1  # [m]
    connect_radius: float = 4.0  # [m]

    def __post_init__(self) -> None:
        for name in ("clearance", "sample_spacing", "check_step", "connect_radius"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"PlannerConfig.{name} must be finite and > 0 [m], got {value!r}")


def clearance(points: ArrayLike, segments: ArrayLike, circles: ArrayLike) -> NDArray:
    """Distance from each point to the nearest wall segment or circle boundary.

    Args:
        points: Query points, shape (P, 2) [m].
        segments: Walls ``[x1, y1, x2, y2]``, shape (S, 4) [m].
        circles: Circles ``[x, y, r]``, shape (K, 3) [m].

    Returns:
        Clearance, shape (P,) [m] (negative inside a circle; inf with no geometry).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    circ = np.asarray(circles, dtype=float).reshape(-1, 3)
    best = np.full(len(p), np.inf)
    if len(seg):
        best = np.minimum(best, np.min(segment_distance(p, seg), axis=1))
    if len(circ):
        dc = np.linalg.norm(p[:, None] - circ[None, :, :2], axis=-1) - circ[None, :, 2]
        best = np.minimum(best, np.min(dc, axis=1))
    return best


def _boundary_points(
    segments: NDArray, circles: NDArray, spacing: float
) -> tuple[NDArray, NDArray]:
    """Sample points along walls and circles, with the id of the body each belongs to."""
    pts, ids = [], []
    for k, (x1, y1, x2, y2) in enumerate(segments):  # map geometry, built once per plan
        n = max(2, int(np.ceil(np.hypot(x2 - x1, y2 - y1) / spacing)) + 1)
        u = np.linspace(0.0, 1.0, n)
        pts.append(np.stack([x1 + u * (x2 - x1), y1 + u * (y2 - y1)], -1))
        ids.append(np.full(n, k))
    base = len(segments)
    for k, (cx, cy, r) in enumerate(circles):
        n = max(8, int(np.ceil(2 * np.pi * r / spacing)))
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        pts.append(np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], -1))
        ids.append(np.full(n, base + k))
    return np.concatenate(pts), np.concatenate(ids)


class VoronoiPlanner:
    """A Voronoi roadmap of one world (walls + circles), queried with A*.

    Args:
        segments: Walls, shape (S, 4) [m]; include the map's bounds as walls.
        circles: Circles ``[x, y, r]``, shape (K, 3) [m].
        config: Planner settings.

    Raises:
        ValueError: fewer than 2 bodies to build a diagram from.
    """

    def __init__(
        self, segments: ArrayLike, circles: ArrayLike, config: PlannerConfig | None = None
    ) -> None:
        import networkx as nx
        from scipy.spatial import Voronoi

        self.config = cfg = PlannerConfig() if config is None else config
        self.segments = np.asarray(segments, dtype=float).reshape(-1, 4)
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        if len(self.segments) + len(self.circles) < 2:
            raise ValueError(
                "VoronoiPlanner needs at least 2 walls or circles to decompose free space, got "
                f"{len(self.segments)} walls and {len(self.circles)} circles"
            )
        pts, body = _boundary_points(self.segments, self.circles, cfg.sample_spacing)
        vor = Voronoi(pts)
        ridge_pts = np.asarray(vor.ridge_points)
        ridge_v = np.asarray(vor.ridge_vertices)
        keep = (ridge_v.min(axis=1) >= 0) & (body[ridge_pts[:, 0]] != body[ridge_pts[:, 1]])
        ridge_v = ridge_v[keep]
        verts = vor.vertices
        vclear = clearance(verts, self.segments, self.circles)
        ok_v = vclear >= cfg.clearance
        ridge_v = ridge_v[ok_v[ridge_v[:, 0]] & ok_v[ridge_v[:, 1]]]
        ridge_v = ridge_v[[self._segment_clear(verts[i], verts[j]) for i, j in ridge_v]]
        used = np.unique(ridge_v)
        self.nodes = verts[used]
        remap = {int(v): k for k, v in enumerate(used)}
        graph = nx.Graph()
        graph.add_nodes_from(range(len(used)))
        for i, j in ridge_v:  # edges of the diagram, built once
            a, b = remap[int(i)], remap[int(j)]
            graph.add_edge(a, b, weight=float(np.linalg.norm(verts[i] - verts[j])))
        self.graph = graph

    def _segment_clear(self, a: NDArray, b: NDArray) -> bool:
        """Whether the straight segment a→b keeps the clearance everywhere."""
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / self.config.check_step)) + 1)
        u = np.linspace(0.0, 1.0, n)[:, None]
        line = a[None] + u * (b - a)[None]
        return bool(np.all(clearance(line, self.segments, self.circles) >= self.config.clearance))

    def _connect(self, p: NDArray, label: str) -> list[tuple[int, float]]:
        cfg = self.config
        c = float(clearance(p[None], self.segments, self.circles)[0])
        if c < cfg.clearance:
            raise ValueError(
                f"no path: the {label} {p.tolist()} is {c:.3f} m from an obstacle, closer than "
                f"the planner's clearance {cfg.clearance} m"
            )
        dist = np.linalg.norm(self.nodes - p, axis=1)
        near = np.flatnonzero(dist <= cfg.connect_radius)
        near = near[np.argsort(dist[near])][:40]
        return [(int(k), float(dist[k])) for k in near if self._segment_clear(p, self.nodes[k])]

    def plan(self, start: ArrayLike, goal: ArrayLike) -> NDArray:
        """Smoothed waypoints from start to goal (the start excluded, the goal last).

        Args:
            start: Start position, shape (2,) [m].
            goal: Goal position, shape (2,) [m].

        Returns:
            Waypoints, shape (W, 2) [m], W ≥ 1.

        Raises:
            ValueError: start or goal too close to an obstacle, or not connected.
        """
        import networkx as nx

        s = np.asarray(start, dtype=float)[:2]
        g = np.asarray(goal, dtype=float)[:2]
        if (
            self._segment_clear(s, g)
            and float(clearance(s[None], self.segments, self.circles)[0]) >= self.config.clearance
        ):
            return g[None].copy()
        s_links, g_links = self._connect(s, "start"), self._connect(g, "goal")
        if not s_links or not g_links:
            which = "start" if not s_links else "goal"
            raise ValueError(
                f"no path: the {which} reaches no roadmap node within "
                f"{self.config.connect_radius} m with clearance {self.config.clearance} m"
            )
        graph = self.graph.copy()
        S, G = -1, -2
        graph.add_weighted_edges_from([(S, k, w) for k, w in s_links])
        graph.add_weighted_edges_from([(G, k, w) for k, w in g_links])
        pos = {S: s, G: g}

        def h(a: int, b: int) -> float:
            pa = pos[a] if a < 0 else self.nodes[a]
            pb = pos[b] if b < 0 else self.nodes[b]
            return float(np.linalg.norm(pa - pb))

        try:
            path = nx.astar_path(graph, S, G, heuristic=h, weight="weight")
        except nx.NetworkXNoPath as exc:
            raise ValueError(
                f"no path from {s.tolist()} to {g.tolist()} with clearance "
                f"{self.config.clearance} m: the goal is unreachable"
            ) from exc
        pts = np.array([pos[k] if k < 0 else self.nodes[k] for k in path])
        return self._smooth(pts)[1:]

    def _smooth(self, pts: NDArray) -> NDArray:
        """Greedy line-of-sight shortcutting: keep a point only when the next is hidden."""
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:  # at most len(pts) iterations, each advances i
            j = len(pts) - 1
            while j > i + 1 and not self._segment_clear(pts[i], pts[j]):
                j -= 1
            out.append(pts[j])
            i = j
        return np.array(out)


def world_walls(world: WorldMap) -> NDArray:
    """A world's wall segments plus its bounds as four walls, shape (S', 4) [m]."""
    seg = np.asarray(world.segments, dtype=float).reshape(-1, 4)
    bounds = getattr(world, "bounds", None)
    if bounds is None:
        return seg
    x0, x1, y0, y1 = bounds
    box = np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]])
    return np.concatenate([seg, box])


def plan_path(
    world: WorldMap,
    start: ArrayLike,
    goal: ArrayLike,
    circles: ArrayLike | None = None,
    config: PlannerConfig | None = None,
) -> NDArray:
    """Plan waypoints in a :class:`~formation_env.world.WorldMap` (Sec. 5.2).

    Args:
        world: The map (its ``segments`` and ``bounds`` are used).
        start: Start position, shape (≥2,) [m].
        goal: Goal position, shape (2,) [m].
        circles: This episode's circles, shape (K, 3) [m]; the map's fixed ones if None.
        config: Planner settings.

    Returns:
        Waypoints, shape (W, 2) [m], the goal last.

    Raises:
        ValueError: no path exists with the configured clearance.
    """
    circ = world.circles if circles is None else circles
    return VoronoiPlanner(world_walls(world), circ, config).plan(start, goal)
