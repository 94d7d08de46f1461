"""Top-down pygame renderer of the formation world.

The renderer draws a :class:`Frame`, plain numpy arrays (poses, obstacles, walls, sonar
points), not the simulator's objects, so the env, the baselines and offline replays all
draw through the same code (:func:`formation_env.env.world_frame` builds one of a
simulated world). GIFs are written by :mod:`formation_env.gif`. World coordinates are
metres with the y axis up; the screen flips y.

pygame-ce is imported only inside :class:`Renderer`, so ``import formation_env.render``
stays cheap; a missing pygame raises :class:`ImportError` with the install command.
Rendering works headless: ``SDL_VIDEODRIVER`` defaults to ``"dummy"`` for
``mode="rgb_array"`` and when no display server is reachable (``setdefault``: a value
set before the first draw wins, so export ``SDL_VIDEODRIVER`` to pick another driver).

>>> import numpy as np
>>> from formation_env.gif import save_gif
>>> renderer = Renderer((-5.0, 5.0, -5.0, 5.0), size=200)
>>> scene = Frame(poses=[[0.0, 0.0, 0.0], [-1.0, 0.5, 0.0]], leader_mask=[True, False],
...               circles=[[2.0, 2.0, 0.5]], text="t = 1.0 s")
>>> image = renderer.draw(scene)
>>> image.shape, image.dtype
((200, 200, 3), dtype('uint8'))
>>> renderer.close()
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.gif import record_episode, save_gif  # re-exported: their old home

if TYPE_CHECKING:
    import pygame

# save_gif and record_episode live in formation_env.gif; importable from here as before
__all__ = ["RENDER_MODES", "Frame", "Palette", "Renderer", "record_episode", "save_gif"]

#: Modes accepted by :class:`Renderer` (the Gymnasium/PettingZoo ``render_mode`` names).
RENDER_MODES: tuple[str, ...] = ("rgb_array", "human")

_PYGAME_INSTALL = 'pip install "pygame-ce>=2.4"'

Color = tuple[int, int, int]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Palette:
    """Colours of the rendered elements, RGB in [0, 255].

    Tests and users may look pixels up by these values: filled bodies, walls and
    obstacles are drawn in exactly these colours (no antialiasing on fills).
    """

    background: Color = (246, 246, 242)
    grid: Color = (226, 226, 220)
    bounds: Color = (150, 150, 150)
    leader: Color = (214, 48, 49)
    follower: Color = (41, 98, 205)
    outline: Color = (25, 25, 25)
    heading: Color = (255, 255, 255)
    obstacle: Color = (128, 128, 128)
    obstacle_edge: Color = (80, 80, 80)
    wall: Color = (40, 40, 40)
    sonar: Color = (255, 160, 0)
    sonar_hit: Color = (230, 90, 0)
    goal: Color = (20, 150, 60)
    text: Color = (20, 20, 20)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if (
                not isinstance(value, tuple)
                or len(value) != 3
                or not all(isinstance(c, int) and 0 <= c <= 255 for c in value)
            ):
                raise ValueError(
                    f"Palette.{field.name} must be an (r, g, b) tuple of ints in [0, 255], "
                    f"got {value!r}"
                )


def _import_pygame(mode: str) -> Any:
    """Import pygame-ce, defaulting to the headless SDL driver where needed.

    Args:
        mode: The render mode, one of :data:`RENDER_MODES`.

    Returns:
        The ``pygame`` module.

    Raises:
        ImportError: pygame-ce is not installed; the message has the install command.
    """
    if mode == "rgb_array" or not _display_available():
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as exc:
        raise ImportError(
            f"formation_env rendering needs pygame-ce; install it with: {_PYGAME_INSTALL}"
        ) from exc
    return pygame


def _display_available() -> bool:
    """Whether a window can be opened: always on macOS/Windows, X11/Wayland elsewhere."""
    if sys.platform in ("darwin", "win32", "cygwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _points(name: str, value: ArrayLike | None, width: int) -> NDArray[np.float64]:
    """Coerce ``value`` to a finite float array of shape (M, width); None gives M = 0."""
    if value is None:
        return np.empty((0, width))
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.empty((0, width))
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape (M, {width}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got non-finite entries")
    return arr


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Frame:
    """What one rendered frame shows: array-likes in, checked and stored as numpy arrays.

    Attributes:
        poses: Robot poses [x, y, theta], shape (R, 3), [m, m, rad], R >= 1.
        leader_mask: True for leader robots (drawn in ``Palette.leader``), shape (R,).
        circles: Circular obstacles [x, y, r], shape (K, 3) [m]; None or empty: none.
        segments: Wall segments [x1, y1, x2, y2], shape (S, 4) [m]; None: none.
        sonar_origins: World positions of each robot's sonars, shape (R, B, 2) [m]
            (B = 16 on the P3AT); given together with ``sonar_hits`` or not at all.
        sonar_hits: World end points of the readings, shape (R, B, 2) [m].
        hit_mask: True where a reading is an echo (its cone, ray and dot are drawn);
            False for no-echo readings at max range (not drawn). Shape (R, B); None:
            every reading an echo.
        slots: Desired follower slot positions, shape (N, 2) [m] (hollow markers).
        trails: Past positions per robot, R arrays of shape (T_i, 2) [m]; trail i takes
            robot i's colour. Empty or None: no trails.
        goal: Leader goal position, shape (2,) [m], or None.
        text: Short status line drawn at the top left, or None.

    Raises:
        ValueError: A field has the wrong shape or non-finite values (naming it).
    """

    poses: NDArray[np.float64]
    leader_mask: NDArray[np.bool_]
    circles: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.empty((0, 3)))
    segments: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.empty((0, 4)))
    sonar_origins: NDArray[np.float64] | None = None
    sonar_hits: NDArray[np.float64] | None = None
    hit_mask: NDArray[np.bool_] | None = None
    slots: NDArray[np.float64] = dataclasses.field(default_factory=lambda: np.empty((0, 2)))
    trails: Sequence[NDArray[np.float64]] = ()
    goal: NDArray[np.float64] | None = None
    text: str | None = None

    def __post_init__(self) -> None:
        pose = _points("poses", self.poses, 3)
        if pose.shape[0] == 0:
            raise ValueError("poses must hold at least one robot, shape (R, 3), got none")
        R = pose.shape[0]
        leader = np.asarray(self.leader_mask, dtype=bool)
        if leader.shape != (R,):
            raise ValueError(f"leader_mask must have shape (R,) = ({R},), got shape {leader.shape}")
        fixed: dict[str, Any] = {
            "poses": pose,
            "leader_mask": leader,
            "circles": _points("circles", self.circles, 3),
            "segments": _points("segments", self.segments, 4),
            "slots": _points("slots", self.slots, 2),
            "trails": _trails(R, self.trails),
        }
        fixed["sonar_origins"], fixed["sonar_hits"], fixed["hit_mask"] = _sonar(
            R, self.sonar_origins, self.sonar_hits, self.hit_mask
        )
        if self.goal is not None:
            goal = np.asarray(self.goal, dtype=np.float64)
            if goal.shape != (2,) or not np.all(np.isfinite(goal)):
                raise ValueError(f"goal must be a finite (2,) point [m] or None, got {self.goal!r}")
            fixed["goal"] = goal
        for name, value in fixed.items():
            object.__setattr__(self, name, value)


def _sonar(
    R: int,
    sonar_origins: ArrayLike | None,
    sonar_hits: ArrayLike | None,
    hit_mask: ArrayLike | None,
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.bool_] | None]:
    """The sonar fields of a :class:`Frame`, checked (all None when not drawn)."""
    if sonar_origins is None and sonar_hits is None:
        return None, None, None
    if sonar_origins is None or sonar_hits is None:
        raise ValueError("sonar_origins and sonar_hits must be given together, got one")
    origins = np.asarray(sonar_origins, dtype=np.float64)
    hits = np.asarray(sonar_hits, dtype=np.float64)
    if origins.ndim != 3 or origins.shape[0] != R or origins.shape[2] != 2:
        raise ValueError(
            f"sonar_origins must have shape (R, B, 2) with R = {R}, got shape {origins.shape}"
        )
    if hits.shape != origins.shape:
        raise ValueError(
            f"sonar_hits must have the shape of sonar_origins {origins.shape}, "
            f"got shape {hits.shape}"
        )
    if not (np.all(np.isfinite(origins)) and np.all(np.isfinite(hits))):
        raise ValueError("sonar_origins and sonar_hits must be finite")
    if hit_mask is None:
        return origins, hits, np.ones(origins.shape[:2], dtype=bool)
    mask = np.asarray(hit_mask, dtype=bool)
    if mask.shape != origins.shape[:2]:
        raise ValueError(
            f"hit_mask must have shape (R, B) = {origins.shape[:2]}, got shape {mask.shape}"
        )
    return origins, hits, mask


def _trails(R: int, trails: Sequence[ArrayLike] | None) -> list[NDArray[np.float64]]:
    """The trails of a :class:`Frame`, checked."""
    if trails is None or len(trails) == 0:
        return []
    if len(trails) != R:
        raise ValueError(
            f"trails must be a list of R = {R} arrays of shape (T_i, 2), got {len(trails)} arrays"
        )
    return [_points(f"trails[{i}]", t, 2) for i, t in enumerate(trails)]


def _nice_step(span: float, max_lines: int = 12) -> float:
    """Smallest grid spacing in {1, 2, 5} x 10^k [m] giving at most ``max_lines`` lines."""
    raw = span / max_lines
    base = 10.0 ** math.floor(math.log10(raw))
    for mult in (1.0, 2.0, 5.0, 10.0):
        if mult * base >= raw:
            return mult * base
    return 10.0 * base


class Renderer:
    """Top-down view of P3AT robots, obstacles, walls, sonar, slots and trails.

    The view maps a world rectangle to the canvas with equal x and y scale, y up.

    * ``bounds`` given: the whole map (plus a 3 % margin) is shown; the canvas has the
      map's aspect ratio with its longer side ``size`` pixels.
    * ``bounds=None`` (open map): the canvas is ``size`` x ``size`` and the view fits the
      robots' bounding box plus a margin (at least ``min_view`` metres wide). With
      ``follow=True`` the view is re-fitted every frame, smoothed exponentially with
      factor ``smoothing``; the robots are always kept inside the view, and a jump of
      the robots outside the current view (e.g. after an env reset) snaps it. With
      ``follow=False`` the fit of the first frame is kept. :meth:`reset_view` forgets
      the current view, so the next frame is fitted afresh.

    Args:
        bounds: Map extent (xmin, xmax, ymin, ymax) [m], or None for an open map.
        mode: ``"rgb_array"`` (:meth:`draw` returns the frame) or ``"human"`` (a
            pygame window, updated at ``fps``).
        size: Canvas size [px] (longer side for a bounded map), at least 64.
        fps: Frame rate of the ``"human"`` window [1/s].
        follow: Open map only: track the robots each frame (see above).
        smoothing: Open map only: fraction in (0, 1] of the way the view moves toward
            the new fit each frame (1 = no smoothing).
        min_view: Open map only: smallest view width [m].
        body_length: Robot body length along its heading [m] (P3AT: 0.50).
        body_width: Robot body width [m] (P3AT: 0.49).
        cone_width: Full width of a drawn sonar cone [rad]; 0 draws rays only.
        palette: Colours.

    Raises:
        ValueError: An argument is out of range.
    """

    def __init__(
        self,
        bounds: tuple[float, float, float, float] | None,
        *,
        mode: str = "rgb_array",
        size: int = 640,
        fps: int = 10,
        follow: bool = True,
        smoothing: float = 0.25,
        min_view: float = 10.0,
        body_length: float = 0.50,
        body_width: float = 0.49,
        cone_width: float = math.radians(15.0),
        palette: Palette | None = None,
    ) -> None:
        if mode not in RENDER_MODES:
            raise ValueError(f"mode must be one of {RENDER_MODES}, got {mode!r}")
        if not isinstance(size, (int, np.integer)) or size < 64:
            raise ValueError(f"size must be an int >= 64 [px], got {size!r}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0 [1/s], got {fps!r}")
        if not 0.0 < smoothing <= 1.0:
            raise ValueError(f"smoothing must be in (0, 1], got {smoothing!r}")
        if not min_view > 0.0:
            raise ValueError(f"min_view must be > 0 [m], got {min_view!r}")
        if not (body_length > 0.0 and body_width > 0.0):
            raise ValueError(
                f"body_length and body_width must be > 0 [m], got {body_length!r}, {body_width!r}"
            )
        if not 0.0 <= cone_width < math.pi:
            raise ValueError(f"cone_width must be in [0, π) [rad], got {cone_width!r}")
        if bounds is not None:
            b = tuple(float(v) for v in bounds)
            if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[0] >= b[1] or b[2] >= b[3]:
                raise ValueError(
                    f"bounds must be finite (xmin, xmax, ymin, ymax) with xmin < xmax and "
                    f"ymin < ymax [m], or None, got {bounds!r}"
                )
            self.bounds: tuple[float, float, float, float] | None = (b[0], b[1], b[2], b[3])
            span_x, span_y = b[1] - b[0], b[3] - b[2]
            if span_x >= span_y:
                self.width, self.height = int(size), max(1, round(size * span_y / span_x))
            else:
                self.width, self.height = max(1, round(size * span_x / span_y)), int(size)
        else:
            self.bounds = None
            self.width = self.height = int(size)
        self.mode = mode
        self.fps = fps
        self.follow = follow
        self.smoothing = float(smoothing)
        self.min_view = float(min_view)
        self.body_length = float(body_length)
        self.body_width = float(body_width)
        self.cone_width = float(cone_width)
        self.palette = palette if palette is not None else Palette()
        # View: centre (cx, cy) [m] and half extents (hx, hy) [m]; None = fit next frame.
        self._view: tuple[float, float, float, float] | None = None
        self._pygame: Any = None
        self._canvas: pygame.Surface | None = None
        self._overlay: pygame.Surface | None = None
        self._window: pygame.Surface | None = None
        self._clock: pygame.time.Clock | None = None
        self._font: pygame.font.Font | None = None

    # ------------------------------------------------------------------ view
    @property
    def scale(self) -> float:
        """Pixels per metre of the last drawn frame (or of the bounded map) [px/m]."""
        if self._view is None:
            if self.bounds is None:
                raise RuntimeError("Renderer.scale of an open map is defined after draw()")
            self._view = self._bounded_view()
        _, _, hx, hy = self._view
        return min(self.width / (2.0 * hx), self.height / (2.0 * hy))

    def reset_view(self) -> None:
        """Forget the current view; the next :meth:`draw` fits it afresh (open map)."""
        if self.bounds is None:
            self._view = None

    def world_to_pixel(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map world points to canvas pixel coordinates with the current view.

        Args:
            points: World points [x, y], shape (..., 2) [m].

        Returns:
            Pixel coordinates [column, row], shape (..., 2) [px]; row 0 is the top.
        """
        scale = self.scale
        assert self._view is not None  # set by self.scale
        cx, cy, _, _ = self._view
        p = np.asarray(points, dtype=np.float64)
        col = (p[..., 0] - cx) * scale + 0.5 * self.width
        row = 0.5 * self.height - (p[..., 1] - cy) * scale
        return np.stack([col, row], axis=-1)

    def _bounded_view(self) -> tuple[float, float, float, float]:
        assert self.bounds is not None
        xmin, xmax, ymin, ymax = self.bounds
        margin = 0.03 * max(xmax - xmin, ymax - ymin)
        return (
            0.5 * (xmin + xmax),
            0.5 * (ymin + ymax),
            0.5 * (xmax - xmin) + margin,
            0.5 * (ymax - ymin) + margin,
        )

    def _update_open_view(self, xy: NDArray[np.float64]) -> None:
        """Fit (and smooth) the square view of an open map to robot positions (R, 2) [m]."""
        body = 0.5 * math.hypot(self.body_length, self.body_width)
        lo, hi = xy.min(axis=0) - body, xy.max(axis=0) + body
        centre = 0.5 * (lo + hi)
        need = 0.5 * float(np.max(hi - lo))  # half extent that just contains the robots
        target_h = max(0.5 * self.min_view, 1.25 * need + 1.0)
        if self._view is None:
            self._view = (float(centre[0]), float(centre[1]), target_h, target_h)
            return
        if not self.follow:
            return
        cx, cy, h, _ = self._view
        outside = bool(np.any(hi < (cx - h, cy - h)) or np.any(lo > (cx + h, cy + h)))
        if outside:  # teleport (reset): snap rather than sweep across the map
            self._view = (float(centre[0]), float(centre[1]), target_h, target_h)
            return
        a = self.smoothing
        cx += a * (float(centre[0]) - cx)
        cy += a * (float(centre[1]) - cy)
        h += a * (target_h - h)
        # Never let a robot leave the view while the smoothed view catches up.
        h = max(h, float(np.max(np.abs(np.concatenate([lo, hi]) - np.tile((cx, cy), 2)))))
        self._view = (cx, cy, h, h)

    # ------------------------------------------------------------------ pygame
    def _ensure_surfaces(self) -> Any:
        pg = self._pygame
        if pg is None:
            pg = self._pygame = _import_pygame(self.mode)
        if self._canvas is None:
            if not pg.font.get_init():
                pg.font.init()
            self._canvas = pg.Surface((self.width, self.height))
            self._overlay = pg.Surface((self.width, self.height), pg.SRCALPHA)
            self._font = pg.font.Font(None, max(16, self.height // 30))
        if self.mode == "human" and self._window is None:
            pg.display.init()
            self._window = pg.display.set_mode((self.width, self.height))
            pg.display.set_caption("formation_env")
            self._clock = pg.time.Clock()
        return pg

    def close(self) -> None:
        """Release the canvas and close the window. Idempotent; a later draw reopens."""
        if self._window is not None and self._pygame is not None:
            self._pygame.display.quit()
        self._window = None
        self._clock = None
        self._canvas = None
        self._overlay = None
        self._font = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ drawing
    def draw(self, frame: Frame) -> NDArray[np.uint8] | None:
        """Draw one frame.

        Layers, bottom to top: grid and map bounds, trails, sonar cones and rays,
        obstacles and walls, sonar hit dots, slots, goal, robots, status text.

        Args:
            frame: What to show.

        Returns:
            ``"rgb_array"``: the image, shape (H, W, 3), uint8. ``"human"``: None (the
            window is updated and the call waits to keep ``fps``).

        Raises:
            TypeError: ``frame`` is not a :class:`Frame`.
        """
        if not isinstance(frame, Frame):
            raise TypeError(f"frame must be a Frame, got {type(frame).__name__}")
        pose = frame.poses
        if self.bounds is None:
            self._update_open_view(pose[:, :2])
        elif self._view is None:
            self._view = self._bounded_view()
        pg = self._ensure_surfaces()
        assert self._canvas is not None
        canvas = self._canvas
        canvas.fill(self.palette.background)
        self._draw_grid(pg, canvas)
        self._draw_bounds(pg, canvas)
        self._draw_trails(pg, canvas, frame)
        origins, hits, echo = frame.sonar_origins, frame.sonar_hits, frame.hit_mask
        if origins is not None and hits is not None and echo is not None:
            # cones with no echo would cover the view with 7 m fans: only echoes are drawn
            self._draw_sonar(pg, origins[echo], hits[echo])
        self._draw_map(pg, canvas, frame)
        if hits is not None and echo is not None:
            self._draw_hits(pg, canvas, hits[echo])
        self._draw_slots_and_goal(pg, canvas, frame)
        self._draw_robots(pg, canvas, pose, frame.leader_mask)
        if frame.text:
            self._draw_text(pg, canvas, frame.text)
        return self._present(pg, canvas)

    def _draw_bounds(self, pg: Any, canvas: pygame.Surface) -> None:
        if self.bounds is not None:
            xmin, xmax, ymin, ymax = self.bounds
            corners = self.world_to_pixel([[xmin, ymax], [xmax, ymax], [xmax, ymin], [xmin, ymin]])
            pg.draw.lines(canvas, self.palette.bounds, True, corners.round().tolist(), 1)

    def _draw_trails(self, pg: Any, canvas: pygame.Surface, frame: Frame) -> None:
        pal = self.palette
        for trail, is_leader in zip(frame.trails, frame.leader_mask):
            if trail.shape[0] >= 2:
                colour = _blend(pal.leader if is_leader else pal.follower, pal.background, 0.45)
                pg.draw.lines(canvas, colour, False, self.world_to_pixel(trail).tolist(), 2)

    def _draw_map(self, pg: Any, canvas: pygame.Surface, frame: Frame) -> None:
        """Obstacles (filled discs) and walls."""
        pal, scale = self.palette, self.scale
        for x, y, r in self._visible_circles(frame.circles):
            centre = self.world_to_pixel((x, y)).tolist()
            radius = max(1, round(r * scale))
            pg.draw.circle(canvas, pal.obstacle, centre, radius)
            pg.draw.circle(canvas, pal.obstacle_edge, centre, radius, 1)
        wall_px = max(2, round(0.06 * scale))
        for x1, y1, x2, y2 in self._visible_segments(frame.segments):
            ends = self.world_to_pixel([[x1, y1], [x2, y2]]).round().tolist()
            pg.draw.line(canvas, pal.wall, ends[0], ends[1], wall_px)

    def _draw_hits(self, pg: Any, canvas: pygame.Surface, hits: NDArray[np.float64]) -> None:
        """A dot at each sonar echo, hits (M, 2) [m]."""
        dot = max(2, round(0.04 * self.scale))
        for p in self.world_to_pixel(hits).tolist():
            pg.draw.circle(canvas, self.palette.sonar_hit, p, dot)

    def _draw_slots_and_goal(self, pg: Any, canvas: pygame.Surface, frame: Frame) -> None:
        pal, scale = self.palette, self.scale
        slot_px = max(3, round(0.18 * scale))
        for p in self.world_to_pixel(frame.slots).tolist():
            pg.draw.circle(canvas, pal.follower, p, slot_px, 2)
        if frame.goal is not None:
            gx, gy = self.world_to_pixel(frame.goal).tolist()
            arm = max(4, round(0.25 * scale))
            pg.draw.line(canvas, pal.goal, (gx - arm, gy - arm), (gx + arm, gy + arm), 3)
            pg.draw.line(canvas, pal.goal, (gx - arm, gy + arm), (gx + arm, gy - arm), 3)
            pg.draw.circle(canvas, pal.goal, (gx, gy), arm, 2)

    def _draw_text(self, pg: Any, canvas: pygame.Surface, text: str) -> None:
        assert self._font is not None
        pal = self.palette
        label = self._font.render(str(text), True, pal.text)
        backing = pg.Surface((label.get_width() + 8, label.get_height() + 4), pg.SRCALPHA)
        backing.fill((*pal.background, 200))
        canvas.blit(backing, (4, 4))
        canvas.blit(label, (8, 6))

    def _present(self, pg: Any, canvas: pygame.Surface) -> NDArray[np.uint8] | None:
        """The image (``"rgb_array"``), or the window updated at ``fps`` (``"human"``)."""
        if self.mode == "human":
            assert self._window is not None and self._clock is not None
            pg.event.pump()
            self._window.blit(canvas, (0, 0))
            pg.display.flip()
            self._clock.tick(self.fps)
            return None
        image = pg.surfarray.array3d(canvas)  # (W, H, 3)
        return np.ascontiguousarray(image.transpose(1, 0, 2), dtype=np.uint8)

    def _visible_circles(self, circ: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self._view is not None
        cx, cy, hx, hy = self._view
        keep = (np.abs(circ[:, 0] - cx) <= hx + circ[:, 2]) & (
            np.abs(circ[:, 1] - cy) <= hy + circ[:, 2]
        )
        return circ[keep]

    def _visible_segments(self, seg: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self._view is not None
        cx, cy, hx, hy = self._view
        xlo, xhi = np.minimum(seg[:, 0], seg[:, 2]), np.maximum(seg[:, 0], seg[:, 2])
        ylo, yhi = np.minimum(seg[:, 1], seg[:, 3]), np.maximum(seg[:, 1], seg[:, 3])
        keep = (xhi >= cx - hx) & (xlo <= cx + hx) & (yhi >= cy - hy) & (ylo <= cy + hy)
        return seg[keep]

    def _draw_grid(self, pg: Any, canvas: pygame.Surface) -> None:
        assert self._view is not None
        cx, cy, hx, hy = self._view
        step = _nice_step(2.0 * max(hx, hy))
        for x in np.arange(math.ceil((cx - hx) / step), math.floor((cx + hx) / step) + 1) * step:
            col = round(float(self.world_to_pixel((x, cy))[0]))
            pg.draw.line(canvas, self.palette.grid, (col, 0), (col, self.height), 1)
        for y in np.arange(math.ceil((cy - hy) / step), math.floor((cy + hy) / step) + 1) * step:
            row = round(float(self.world_to_pixel((cx, y))[1]))
            pg.draw.line(canvas, self.palette.grid, (0, row), (self.width, row), 1)

    def _draw_sonar(self, pg: Any, origins: NDArray[np.float64], hits: NDArray[np.float64]) -> None:
        """Faint cones and rays, origins and hits of shape (M, 2) [m], on an alpha overlay."""
        assert self._overlay is not None and self._canvas is not None
        overlay = self._overlay
        overlay.fill((0, 0, 0, 0))
        ray = hits - origins
        half = 0.5 * self.cone_width
        o_px = self.world_to_pixel(origins)
        h_px = self.world_to_pixel(hits)
        if half > 0.0:
            c, s = math.cos(half), math.sin(half)
            left = origins + ray @ np.array([[c, s], [-s, c]])  # ray rotated by +half
            right = origins + ray @ np.array([[c, -s], [s, c]])  # ray rotated by -half
            l_px, r_px = self.world_to_pixel(left), self.world_to_pixel(right)
            for o, a, b in zip(o_px.tolist(), l_px.tolist(), r_px.tolist()):
                pg.draw.polygon(overlay, (*self.palette.sonar, 28), [o, a, b])
        for o, h in zip(o_px.tolist(), h_px.tolist()):
            pg.draw.line(overlay, (*self.palette.sonar, 110), o, h, 1)
        self._canvas.blit(overlay, (0, 0))

    def _draw_robots(
        self, pg: Any, canvas: pygame.Surface, pose: NDArray[np.float64], leader: NDArray[np.bool_]
    ) -> None:
        pal = self.palette
        scale = self.scale
        hl, hw = 0.5 * self.body_length, 0.5 * self.body_width
        body = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])  # robot frame [m]
        tick = np.array([[0.0, 0.0], [hl + 0.12, 0.0]])
        small = hl * scale < 3.0  # too far zoomed out for a readable rectangle
        for (x, y, theta), is_leader in zip(pose, leader):
            colour = pal.leader if is_leader else pal.follower
            rot = np.array(
                [[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]]
            )
            centre = np.array([x, y])
            if small:
                pg.draw.circle(canvas, colour, self.world_to_pixel(centre).tolist(), 3)
                continue
            corners = self.world_to_pixel(centre + body @ rot).tolist()
            pg.draw.polygon(canvas, colour, corners)
            pg.draw.polygon(canvas, pal.outline, corners, 1)
            ends = self.world_to_pixel(centre + tick @ rot).tolist()
            pg.draw.line(canvas, pal.outline, ends[0], ends[1], max(3, round(0.07 * scale)))
            pg.draw.line(canvas, pal.heading, ends[0], ends[1], max(1, round(0.03 * scale)))


def _blend(a: Color, b: Color, t: float) -> Color:
    """Colour ``t`` of the way from ``a`` to ``b``."""
    return (
        round(a[0] + t * (b[0] - a[0])),
        round(a[1] + t * (b[1] - a[1])),
        round(a[2] + t * (b[2] - a[2])),
    )
