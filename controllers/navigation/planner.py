"""Path planning on the Voronoi decomposition of a map's free space (thesis Sec. 5.2).

The thesis plans the leader's sub-goals by a Voronoi decomposition of the office map
and A* over its graph. Here:

1. Points are sampled along every wall segment, every circle's boundary and the map's
   bounds (``sample_spacing`` apart).
2. ``scipy.spatial.Voronoi`` of those points: its finite ridges between points of
   *different* obstacles form the generalized Voronoi diagram, the set of points
   equidistant from the two nearest obstacles, i.e. the centre lines of corridors,
   doors and the gaps between circles.
3. Edges are kept when every point along them (checked every ``check_step``) is at
   least ``min_clearance`` from every wall and circle; each edge remembers the least
   clearance along it.
4. A query runs A* (networkx, Euclidean heuristic) over the edges with at least
   ``clearance``, start and goal joined to the nodes they see in a straight line with
   the same clearance. An edge narrower than ``preferred_clearance`` (e.g. the
   formation's half-width plus the robot radius) costs more, in proportion to how
   much narrower it is, so that the path keeps to wide passages where the map has
   them: the centre of a hallway rather than the side the shortest path would hug.
   (Formation-aware planning goes beyond the thesis, whose planner serves the leader
   alone.)
5. The node path is smoothed by greedy line-of-sight shortcuts that keep the
   clearance the skipped part of the path had (up to ``preferred_clearance``).

:meth:`VoronoiPlanner.plan` raises ``ValueError`` naming the reason when no path
exists. :meth:`VoronoiPlanner.route` never raises: it relaxes the clearance to
``min_clearance``, backs a start (or goal) that lies inside the clearance off to the
nearest point outside it, and as a last resort returns the straight line to the goal
(the leader's reactive behaviours and its speed governor then handle the way).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.geometry import segment_distance

if TYPE_CHECKING:
    from formation_env.world import WorldMap

__all__ = ["PlannerConfig", "VoronoiPlanner", "clearance", "plan_path", "world_walls"]


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    """Settings of the Voronoi planner.

    Attributes:
        clearance: Minimal distance of the path from any wall or circle [m]; the robot's
            collision radius plus a margin.
        min_clearance: The least clearance a relaxed plan may keep (``route``) [m].
        preferred_clearance: Edges narrower than this cost more (0: off) [m].
        width_weight: Extra cost per metre of edge at zero clearance, relative to its
            length, falling linearly to 0 at ``preferred_clearance`` [-].
        sample_spacing: Spacing of the boundary points fed to the Voronoi diagram [m].
        check_step: Spacing of the clearance checks along an edge [m].
        connect_radius: Start and goal connect to graph nodes within this distance [m].
    """

    clearance: float = 0.6  # [m]
    min_clearance: float = 0.4  # [m]
    preferred_clearance: float = 0.0  # [m]
    width_weight: float = 3.0  # [-]
    sample_spacing: float = 0.15  # [m]
    check_step: float = 0.1  # [m]
    connect_radius: float = 4.0  # [m]

    def __post_init__(self) -> None:
        positive = ("clearance", "min_clearance", "sample_spacing", "check_step", "connect_radius")
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"PlannerConfig.{name} must be finite and > 0 [m], got {value!r}")
        for name in ("preferred_clearance", "width_weight"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"PlannerConfig.{name} must be finite and >= 0, got {value!r}")
        if self.min_clearance > self.clearance:
            raise ValueError(
                f"PlannerConfig.min_clearance must be <= clearance ({self.clearance}), "
                f"got {self.min_clearance!r}"
            )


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
    for k, (x1, y1, x2, y2) in enumerate(segments):  # map geometry, built once per roadmap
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

        self.config = cfg = PlannerConfig() if config is None else config
        self.segments = np.asarray(segments, dtype=float).reshape(-1, 4)
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        if len(self.segments) + len(self.circles) < 2:
            raise ValueError(
                "VoronoiPlanner needs at least 2 walls or circles to decompose free space, got "
                f"{len(self.segments)} walls and {len(self.circles)} circles"
            )
        verts, ridges = self._diagram(self.segments, self.circles)
        if cfg.preferred_clearance > 0.0 and len(self.circles) and len(self.segments) >= 2:
            # the walls' own diagram adds their centre lines (a hallway's axis), which a
            # diagram with the circles bends around small furniture; the two are joined
            # where their vertices lie within half a metre
            from scipy.spatial import cKDTree

            v2, r2 = self._diagram(self.segments, np.zeros((0, 3)))
            pairs = cKDTree(verts).query_ball_tree(cKDTree(v2), 0.5)
            link = np.array([(i, len(verts) + j) for i, js in enumerate(pairs) for j in js[:2]])
            ridges = np.concatenate([ridges, r2 + len(verts), link.reshape(-1, 2)])
            verts = np.concatenate([verts, v2])
        ok_v = clearance(verts, self.segments, self.circles) >= cfg.min_clearance
        ridges = ridges[ok_v[ridges[:, 0]] & ok_v[ridges[:, 1]]]
        a, b = verts[ridges[:, 0]], verts[ridges[:, 1]]
        edge_clear = self._edges_clearance(a, b, self.circles)
        keep = edge_clear >= cfg.min_clearance
        ridges, edge_clear, a, b = ridges[keep], edge_clear[keep], a[keep], b[keep]
        wall_clear = self._edges_clearance(a, b, self.circles[:0])
        length = np.linalg.norm(b - a, axis=1)
        used = np.unique(ridges)
        self.nodes = verts[used]
        self.node_clearance = clearance(self.nodes, self.segments, self.circles)
        remap = np.full(len(verts), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        graph = nx.Graph()
        graph.add_nodes_from(range(len(used)))
        graph.add_edges_from(
            (int(i), int(j), {"length": float(n), "clear": float(c), "weight": self._cost(n, w)})
            for i, j, n, c, w in zip(remap[ridges[:, 0]], remap[ridges[:, 1]], length, edge_clear,
                                     wall_clear)
        )  # fmt: skip
        self.graph = graph

    def _edges_clearance(self, a: NDArray, b: NDArray, circles: NDArray) -> NDArray:
        """Least clearance along each segment a→b (sampled every check_step), shape (E,) [m]."""
        if len(a) == 0:
            return np.zeros(0)
        count = np.ceil(np.linalg.norm(b - a, axis=1) / self.config.check_step).astype(np.int64) + 1
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        edge = np.repeat(np.arange(len(a)), count)
        u = (np.arange(len(edge)) - start[edge]) / np.maximum(count[edge] - 1, 1)
        pts = a[edge] + u[:, None] * (b - a)[edge]
        c = np.concatenate(
            [clearance(pts[lo : lo + 16384], self.segments, circles)
             for lo in range(0, len(pts), 16384)]  # bounded memory
        )  # fmt: skip
        return np.minimum.reduceat(c, start)

    def _diagram(self, segments: NDArray, circles: NDArray) -> tuple[NDArray, NDArray]:
        """Vertices and finite ridges (vertex pairs) of the generalized Voronoi diagram."""
        from scipy.spatial import Voronoi

        pts, body = _boundary_points(segments, circles, self.config.sample_spacing)
        vor = Voronoi(pts)
        ridge_pts = np.asarray(vor.ridge_points)
        ridge_v = np.asarray(vor.ridge_vertices)
        keep = (ridge_v.min(axis=1) >= 0) & (body[ridge_pts[:, 0]] != body[ridge_pts[:, 1]])
        return vor.vertices, ridge_v[keep].reshape(-1, 2)

    def _cost(self, length: float, clear: float) -> float:
        """Edge cost: its length, more where it is narrower than the preferred clearance."""
        pref, w = self.config.preferred_clearance, self.config.width_weight
        if pref <= 0.0:
            return length
        return length * (1.0 + w * max(0.0, pref - clear) / pref)

    def _line_clearance(self, a: NDArray, b: NDArray, walls_only: bool = False) -> float:
        """The least clearance along the straight segment a→b (from walls alone) [m]."""
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / self.config.check_step)) + 1)
        u = np.linspace(0.0, 1.0, n)[:, None]
        line = a[None] + u * (b - a)[None]
        circles = self.circles[:0] if walls_only else self.circles
        return float(np.min(clearance(line, self.segments, circles)))

    def _connect(self, p: NDArray, label: str, need: float) -> list[tuple[int, float, float]]:
        cfg = self.config
        c = float(clearance(p[None], self.segments, self.circles)[0])
        if c < need:
            raise ValueError(
                f"no path: the {label} {p.tolist()} is {c:.3f} m from an obstacle, closer than "
                f"the planner's clearance {need} m"
            )
        dist = np.linalg.norm(self.nodes - p, axis=1)
        near = np.flatnonzero(dist <= cfg.connect_radius)
        near = near[np.argsort(dist[near])][:40]
        out = []
        for k in near:
            if self._line_clearance(p, self.nodes[k]) >= need:
                wall_c = self._line_clearance(p, self.nodes[k], walls_only=True)
                out.append((int(k), float(dist[k]), wall_c))
        return out

    def plan(self, start: ArrayLike, goal: ArrayLike, clearance_: float | None = None) -> NDArray:
        """Smoothed waypoints from start to goal (the start excluded, the goal last).

        Args:
            start: Start position, shape (2,) [m].
            goal: Goal position, shape (2,) [m].
            clearance_: Clearance to keep (default ``config.clearance``) [m].

        Returns:
            Waypoints, shape (W, 2) [m], W ≥ 1.

        Raises:
            ValueError: start or goal too close to an obstacle, or not connected.
        """
        import networkx as nx

        need = self.config.clearance if clearance_ is None else float(clearance_)
        s = np.asarray(start, dtype=float)[:2]
        g = np.asarray(goal, dtype=float)[:2]
        s_links, g_links = self._connect(s, "start", need), self._connect(g, "goal", need)
        direct = self._line_clearance(s, g)
        wide = self._line_clearance(s, g, walls_only=True)
        if direct >= need and wide >= min(self.config.preferred_clearance, self._path_floor(s, g)):
            return g[None].copy()
        if not s_links or not g_links:
            which = "start" if not s_links else "goal"
            raise ValueError(
                f"no path: the {which} reaches no roadmap node within "
                f"{self.config.connect_radius} m with clearance {need} m"
            )
        clear = nx.get_edge_attributes(self.graph, "clear")
        graph = nx.Graph(self.graph.edge_subgraph(e for e, c in clear.items() if c >= need))
        S, G = -1, -2
        graph.add_edges_from((S, k, {"weight": self._cost(w, c)}) for k, w, c in s_links)
        graph.add_edges_from((G, k, {"weight": self._cost(w, c)}) for k, w, c in g_links)
        if direct >= need:
            wall_c = self._line_clearance(s, g, walls_only=True)
            graph.add_edge(S, G, weight=self._cost(float(np.linalg.norm(g - s)), wall_c))
        pos = {S: s, G: g}

        def h(a: int, b: int) -> float:
            pa = pos[a] if a < 0 else self.nodes[a]
            pb = pos[b] if b < 0 else self.nodes[b]
            return float(np.linalg.norm(pa - pb))

        try:
            path = nx.astar_path(graph, S, G, heuristic=h, weight="weight")
        except nx.NetworkXNoPath as exc:
            raise ValueError(
                f"no path from {s.tolist()} to {g.tolist()} with clearance {need} m: "
                "the goal is unreachable"
            ) from exc
        pts = np.array([pos[k] if k < 0 else self.nodes[k] for k in path])
        return self._smooth(pts, need)[1:]

    def _path_floor(self, s: NDArray, g: NDArray) -> float:
        """Wall clearance of the start and goal: a straight line needs no more than they have."""
        return float(np.min(clearance(np.stack([s, g]), self.segments, self.circles[:0])))

    def _smooth(self, pts: NDArray, need: float) -> NDArray:
        """Greedy line-of-sight shortcutting that keeps the skipped path's clearance.

        A shortcut from point i to j must keep ``min(preferred, least clearance of the
        points i..j)``, at least ``need``: cutting across a hallway's corner toward a
        door is fine, hugging a wall the roadmap kept away from is not.
        """
        pref = self.config.preferred_clearance
        pc = clearance(pts, self.segments, self.circles[:0])  # from walls
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:  # at most len(pts) iterations, each advances i
            j = len(pts) - 1
            while j > i + 1:
                wide = min(pref, float(pc[i : j + 1].min()))
                if (
                    self._line_clearance(pts[i], pts[j]) >= need
                    and self._line_clearance(pts[i], pts[j], walls_only=True) >= wide
                ):
                    break
                j -= 1
            out.append(pts[j])
            i = j
        return np.array(out)

    def free_point(self, p: ArrayLike, need: float) -> NDArray | None:
        """The nearest point with at least ``need`` clearance, on rings around p (≤ 3 m)."""
        q = np.asarray(p, float)[:2]
        for ring in np.arange(0.0, 3.0001, 0.1):  # 31 rings at most
            n = max(1, int(np.ceil(2 * np.pi * ring / 0.1)))
            ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
            cand = q + ring * np.stack([np.cos(ang), np.sin(ang)], -1)
            ok = clearance(cand, self.segments, self.circles) >= need
            if ok.any():
                return cand[np.flatnonzero(ok)[0]]
        return None

    def route(self, start: ArrayLike, goal: ArrayLike) -> tuple[NDArray, str]:
        """Waypoints from start to goal that never raise (see the module docstring).

        Returns:
            ``(waypoints (W, 2), status)``; status is ``"ok"``, ``"relaxed"`` (kept only
            ``min_clearance``), ``"backed_off"`` (the start or goal moved out of the
            clearance first) or ``"straight"`` (no path: the straight line).
        """
        cfg = self.config
        s = np.asarray(start, dtype=float)[:2]
        g = np.asarray(goal, dtype=float)[:2]
        for need, status in ((cfg.clearance, "ok"), (cfg.min_clearance, "relaxed")):
            try:
                return self.plan(s, g, need), status
            except ValueError:
                pass
        s2 = self.free_point(s, cfg.min_clearance)
        g2 = self.free_point(g, cfg.min_clearance)
        if s2 is not None and g2 is not None:
            try:
                wps = self.plan(s2, g2, cfg.min_clearance)
            except ValueError:
                pass
            else:
                head = [s2[None]] if np.linalg.norm(s2 - s) > 1e-9 else []
                return np.concatenate([*head, wps[:-1], g[None]]), "backed_off"
        return g[None].copy(), "straight"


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
