"""Perception for the DES experts: sonar hits, obstacle and wall geometry, DES events.

The 16 sonars (SPEC §2, :data:`formation_env.kernels.P3AT_SONARS`) give one range per
cone. A reading below ``max_range`` is an echo at the cone's axis::

    hit_i = p + R(θ) m_i + r_i (cos(θ + h_i), sin(θ + h_i))

with mount m_i and heading h_i. From the hits:

* **obstacle** (the nearest echo ahead): with ≥ 3 neighbouring echoes a Kåsa circle fit,
  else a circle of ``default_radius`` behind the echo along the ray. Where the ray meets
  the surface along its normal, that circle contains every smaller one tangent there, so
  an over-estimated radius is the safe side; an oblique echo shifts the centre sideways
  (by up to ~0.3 m in the tests), which the avoidance margin must absorb.
  ``geometry="map"`` (ablation) snaps the echo to the map: the circle it lies on, a
  wall's contact point, or else another robot.
* **wall** (at a side): the two 90° sonars of that side and the 50° one, fitted with a
  line (PCA); a wall when the fit's residual is below ``line_tol``. With
  ``geometry="map"`` the nearest wall segment on that side.

Events (thresholds in :class:`PerceptionConfig`): β1 detect obstacle, β2 detect wall,
β3 detect free space (with hysteresis: ``release_margin`` on the range,
``release_angle`` on the "ahead" sector, and free for ``release_after``), γ1 leader lost
(invisible for ``lost_after``), γ2 leader detected.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.robot import P3AT_SONARS

__all__ = [
    "GEOMETRY",
    "Obstacle",
    "PerceptionConfig",
    "Wall",
    "fit_circle",
    "fit_line",
    "perceive_obstacle",
    "perceive_wall",
    "sonar_hits",
    "track_wall",
]

GEOMETRY = ("sonar", "map")
_LEFT, _RIGHT = (15, 0, 1), (8, 7, 6)


@dataclass(frozen=True, kw_only=True)
class PerceptionConfig:
    """Thresholds of the sonar events and of the geometry fits.

    Attributes:
        obstacle_range: An echo ahead nearer than this signals an obstacle (β1) [m].
        wall_range: Side echoes nearer than this signal a wall (β2) [m].
        release_margin: Free space (β3) once readings exceed the thresholds by this [m].
        release_angle: While avoiding, the "ahead" sector is this much wider [rad].
        release_after: Free space (β3) once free for this long [s].
        ahead_angle: Sonars whose axis is within this of the heading look "ahead" [rad].
        cluster_gap: Neighbouring echoes closer than this belong to one body [m].
        default_radius: Radius assumed for an obstacle seen by fewer than 3 sonars [m].
        max_radius: A fitted circle larger than this is not an obstacle [m].
        line_tol: RMS residual below which side echoes are a wall [m].
        parallel_tol: The two 90° sonars of a side differ by less than this along a
            wall [m].
        lost_after: The leader invisible this long fires "leader lost" (γ1) [s].
        max_range: Sonar range meaning "no echo" [m].
        geometry: ``"sonar"`` (fitted from echoes) or ``"map"`` (map-aided ablation).
    """

    obstacle_range: float = 0.8  # [m]
    wall_range: float = 0.9  # [m]
    release_margin: float = 0.3  # [m]
    release_angle: float = 0.4  # [rad]
    release_after: float = 0.5  # [s]
    ahead_angle: float = 0.9  # [rad]
    cluster_gap: float = 0.45  # [m]
    default_radius: float = 0.6  # [m]
    max_radius: float = 1.2  # [m]
    line_tol: float = 0.05  # [m]
    parallel_tol: float = 0.4  # [m]
    lost_after: float = 1.5  # [s]
    max_range: float = 7.0  # [m]
    geometry: str = "sonar"

    def __post_init__(self) -> None:
        for name in (
            "obstacle_range",
            "wall_range",
            "ahead_angle",
            "cluster_gap",
            "default_radius",
            "max_radius",
            "line_tol",
            "parallel_tol",
            "max_range",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"PerceptionConfig.{name} must be finite and > 0, got {value!r}")
        for name in ("release_margin", "release_angle", "release_after", "lost_after"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"PerceptionConfig.{name} must be finite and >= 0, got {value!r}")
        if self.geometry not in GEOMETRY:
            raise ValueError(
                f"PerceptionConfig.geometry must be one of {GEOMETRY}, got {self.geometry!r}"
            )


class Obstacle(NamedTuple):
    """A perceived obstacle: centre (2,) [m], radius [m], kind ('circle', 'contact', 'robot')."""

    centre: NDArray
    radius: float
    kind: str


class Wall(NamedTuple):
    """A perceived wall: a point on it (2,), unit direction (2,) along the robot's heading,
    the side it is on (+1 left, −1 right), and its distance from the robot centre [m]."""

    point: NDArray
    direction: NDArray
    side: int
    distance: float


def sonar_hits(pose: ArrayLike, ranges: ArrayLike, max_range: float) -> tuple[NDArray, NDArray]:
    """Echo points of every sonar in the world frame.

    Args:
        pose: Robot poses [x, y, θ], shape (..., 3) [m, m, rad].
        ranges: Sonar ranges, shape (..., 16) [m].
        max_range: "No echo" range [m].

    Returns:
        ``(points (..., 16, 2), valid (..., 16))``.
    """
    p = np.asarray(pose, dtype=float)
    r = np.asarray(ranges, dtype=float)
    c, s = np.cos(p[..., 2:3]), np.sin(p[..., 2:3])
    mx, my, mh = P3AT_SONARS[:, 0], P3AT_SONARS[:, 1], P3AT_SONARS[:, 2]
    ox = p[..., 0:1] + c * mx - s * my
    oy = p[..., 1:2] + s * mx + c * my
    ang = p[..., 2:3] + mh
    pts = np.stack([ox + r * np.cos(ang), oy + r * np.sin(ang)], -1)
    return pts, r < max_range - 1e-6


def fit_circle(points: ArrayLike) -> tuple[NDArray, float, float]:
    """Kåsa algebraic circle fit: ``x² + y² + D x + E y + F = 0`` by least squares.

    Args:
        points: Shape (n, 2), n ≥ 3 [m].

    Returns:
        ``(centre (2,), radius, rms residual)`` [m].
    """
    p = np.asarray(points, dtype=float)
    A = np.column_stack([p, np.ones(len(p))])
    b = -np.sum(p * p, axis=1)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    c = np.array([-D / 2, -E / 2])
    r = float(np.sqrt(max(c @ c - F, 0.0)))
    rms = float(np.sqrt(np.mean((np.linalg.norm(p - c, axis=1) - r) ** 2)))
    return c, r, rms


def fit_line(points: ArrayLike) -> tuple[NDArray, NDArray, float]:
    """Total-least-squares line fit (PCA).

    Args:
        points: Shape (n, 2), n ≥ 2 [m].

    Returns:
        ``(centroid (2,), unit direction (2,), rms normal residual)``.
    """
    p = np.asarray(points, dtype=float)
    m = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - m)
    direction = vt[0]
    normal = np.array([-direction[1], direction[0]])
    rms = float(np.sqrt(np.mean(((p - m) @ normal) ** 2)))
    return m, direction, rms


def _nearest_on_segments(q: NDArray, seg: NDArray) -> tuple[NDArray, NDArray]:
    """Distance from q (2,) to each segment (S,) and the foot points (S, 2)."""
    a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
    u = np.clip(((q - a) * e).sum(1) / np.maximum((e * e).sum(1), 1e-12), 0.0, 1.0)
    foot = a + u[:, None] * e
    return np.linalg.norm(foot - q, axis=1), foot


def perceive_obstacle(
    pose: NDArray,
    pts: NDArray,
    valid: NDArray,
    ranges: NDArray,
    cfg: PerceptionConfig,
    threshold: float,
    *,
    segments: NDArray | None = None,
    circles: NDArray | None = None,
    robot_radius: float = 0.3,
    ahead_angle: float | None = None,
) -> Obstacle | None:
    """The nearest obstacle ahead within ``threshold`` of a sonar, or None.

    Args:
        pose: Robot pose (3,).
        pts, valid, ranges: One robot's echoes (16, 2), (16,), (16,).
        cfg: Perception settings.
        threshold: Range threshold [m] (``obstacle_range``, or more for hysteresis).
        segments, circles: Map geometry, used with ``geometry="map"``.
        robot_radius: Radius of other robots (map mode: echoes on no map body) [m].
        ahead_angle: Half-width of the "ahead" sector (default ``cfg.ahead_angle``;
            wider while avoiding, for hysteresis) [rad].
    """
    half = cfg.ahead_angle if ahead_angle is None else ahead_angle
    ahead = np.abs(np.angle(np.exp(1j * P3AT_SONARS[:, 2]))) <= half
    cand = valid & ahead & (ranges < threshold)
    if not cand.any():
        return None
    k = int(np.flatnonzero(cand)[np.argmin(ranges[cand])])
    hit = pts[k]
    ray = np.array([np.cos(pose[2] + P3AT_SONARS[k, 2]), np.sin(pose[2] + P3AT_SONARS[k, 2])])
    if cfg.geometry == "map":
        best, kind, centre, radius = np.inf, "robot", hit + robot_radius * ray, robot_radius
        if circles is not None and len(circles):
            dc = np.abs(np.linalg.norm(circles[:, :2] - hit, axis=1) - circles[:, 2])
            j = int(np.argmin(dc))
            if dc[j] < 0.15:
                best, kind, centre, radius = (
                    dc[j],
                    "circle",
                    circles[j, :2].copy(),
                    float(circles[j, 2]),
                )
        if segments is not None and len(segments):
            ds, foot = _nearest_on_segments(hit, segments)
            j = int(np.argmin(ds))
            if ds[j] < min(best, 0.15):
                kind, centre, radius = "contact", foot[j], 0.0
        return Obstacle(centre, radius, kind)
    # sonar mode: the cluster of neighbouring echoes around the nearest one
    members = [k]
    for step in (1, -1):
        j = k
        for _ in range(3):  # at most 3 neighbours each way
            n = (j + step) % 16
            if not valid[n] or np.linalg.norm(pts[n] - pts[j]) > cfg.cluster_gap:
                break
            members.append(n)
            j = n
    if len(members) >= 3:
        c, r, rms = fit_circle(pts[members])
        _, _, line_rms = fit_line(pts[members])
        if line_rms < cfg.line_tol:  # a flat surface ahead: a wall's contact point
            return Obstacle(hit.copy(), 0.0, "contact")
        if rms < cfg.line_tol and 0.1 <= r <= cfg.max_radius and (c - hit) @ ray > 0:
            return Obstacle(c, max(r, 0.1), "circle")
    return Obstacle(hit + cfg.default_radius * ray, cfg.default_radius, "circle")


def perceive_wall(
    pose: NDArray,
    pts: NDArray,
    valid: NDArray,
    ranges: NDArray,
    cfg: PerceptionConfig,
    threshold: float,
    *,
    segments: NDArray | None = None,
) -> Wall | None:
    """The nearer wall at the robot's side within ``threshold``, or None.

    Args:
        pose: Robot pose (3,).
        pts, valid, ranges: One robot's echoes (16, 2), (16,), (16,).
        cfg: Perception settings.
        threshold: Range threshold of the side sonars [m].
        segments: Map walls, used with ``geometry="map"``.
    """
    heading = np.array([np.cos(pose[2]), np.sin(pose[2])])
    found: list[Wall] = []
    for side, group in ((1, _LEFT), (-1, _RIGHT)):
        g = list(group)
        both = valid[g[0]] and valid[g[1]] and max(ranges[g[0]], ranges[g[1]]) < threshold
        if not both or abs(ranges[g[0]] - ranges[g[1]]) > cfg.parallel_tol:
            continue  # a wall alongside: both 90° sonars of the side echo at similar ranges
        if cfg.geometry == "map" and segments is not None and len(segments):
            q = pts[g[1]]
            ds, _foot = _nearest_on_segments(q, segments)
            j = int(np.argmin(ds))
            if ds[j] > 0.15:
                continue
            e = segments[j, 2:] - segments[j, :2]
            direction = e / max(np.linalg.norm(e), 1e-12)
            d_c, foot_c = _nearest_on_segments(pose[:2], segments[j : j + 1])
            point, dist = foot_c[0], float(d_c[0])
        else:
            use = [i for i in g if valid[i] and ranges[i] < threshold + 0.5]
            point0, direction, rms = fit_line(pts[use])
            if rms > cfg.line_tol:
                continue
            normal = np.array([-direction[1], direction[0]])
            off = (pose[:2] - point0) @ normal
            point, dist = pose[:2] - off * normal, float(abs(off))
        if direction @ heading < 0:
            direction = -direction
        found.append(Wall(np.asarray(point, float), direction, side, dist))
    if not found:
        return None
    return min(found, key=lambda w: w.distance)


def track_wall(
    point: NDArray, direction: NDArray, wall: Wall, smoothing: float
) -> tuple[NDArray, NDArray]:
    """A followed wall's memory moved onto the latest fit, keeping its place along it.

    A line fitted once when wall following starts is off by a few degrees, and a
    virtual robot sliding along it drifts off the real wall by that much per metre.
    Each step the direction is low-passed toward the new fit (sign kept) and the point
    is projected onto the new line.

    Args:
        point: The virtual robot on the remembered wall (2,) [m].
        direction: The remembered unit direction (2,).
        wall: The wall perceived this step.
        smoothing: Weight of the remembered direction, in [0, 1).

    Returns:
        ``(point, direction)`` on the refreshed line.
    """
    new = wall.direction if wall.direction @ direction >= 0 else -wall.direction
    d = smoothing * direction + (1.0 - smoothing) * new
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    return wall.point + ((point - wall.point) @ d) * d, d
