"""The team layer of Chapter 5: where each follower should be, and how fast the leader goes.

The thesis's followers hold rigid slots ``(d^d, β^d)`` behind a leader that navigates
alone. In an office that fails as a team: a slot lies inside a wall or in the next
room, a 4 m wide line cannot pass a 1.6 m door, a rigid formation swings its outer
followers metres around at every corner, and a leader that never waits arrives with
its followers rooms behind. This module adds what the thesis lists as future work
(changes of the formation's shape, Ch. 6), as a small protocol between the leader and
its followers over a team channel (:class:`TeamChannel`):

* **Followers → leader:** each follower broadcasts its own measured pose and speed.
* **Leader → followers:** the leader, which knows the map it plans on, sends each
  follower a *reference point* in the world frame and its velocity (and the same
  point as a slot ``(d*, β*)`` relative to the leader). The reference is a point that
  moves continuously through free space, at most ``ref_speed``, toward the follower's
  *desired point*:

  - **moving:** the slot ``(o_x, o_y) = d^d (cos β^d, sin β^d)`` laid along the
    leader's own trail: the trail point ``a = −o_x`` metres back (ahead of the leader
    along its heading when ``a < 0``), shifted ``o_y`` across the trail's direction
    there. On a straight path that is the rigid slot; round a corner the followers
    turn where the leader turned instead of sweeping round it. The shift stops
    ``wall_margin`` short of the first wall or obstacle across the trail, so the
    formation narrows past furniture and through doors, and widens again after. A
    desired point within ``2 r + spacing_margin`` of one already placed (the leader's
    first, then the followers' in queue order: along the trail, front first) moves
    back along the trail until it is clear: through a door the formation queues into a
    column, in the order the followers arrive, and re-forms behind it.
  - **stopped at the goal:** the feasible slot (:func:`formation_env.geometry.feasible_slots`:
    the rigid slot moved out of walls and obstacles into the leader's room), straight
    when the way is free, else by the farthest point of a grid search's shortest way
    round walls, furniture, the leader and the team mates where they stand that the
    follower sees straight (:func:`_via`). When the mates shut every way (one still
    filing into the room through the door), the way round the map alone, and the
    reference queues behind them: it comes no nearer than ``2 r + spacing_margin`` to
    a mate it is closing on.
  - **cut off:** a reference that has found no lane it can enter for ``_CUT_OFF``
    seconds (its follower in another room or behind a wall) heads, from where its
    follower stands, for the feasible slot by the grid search's way round the walls
    (:func:`_via`) until a lane opens: a follower is never left waiting for good.

  Each reference is pushed out of walls and obstacles (to ``r + ref_margin``) after
  every move, so it never passes through one. The trail leads through free space
  (the leader drove it), so a follower that tracks its reference never has to.
* **Pace:** the leader's command is scaled, keeping its curvature, so that the slots
  abreast of it could follow: ``|v| + |ω| w ≤ team_speed`` (w: the reach of the slots
  abreast or ahead of it). And it slows while the worst follower lags its desired point
  by more than ``lag_slow`` metres, to ``min_pace`` of its speed at ``lag_stop`` (never
  to a full stop: one truly stuck follower does not deadlock the team).

Each follower still senses for itself: its sonars drive its DES (obstacle and wall
events), its leader measurement the "leader lost" event, its measured pose the
tracking of the reference. With no follower expert on the channel (a learned follower
policy, say) the leader navigates alone, as in the thesis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.geometry import _OFFSETS, _crosses, _to_segment, feasible_slots, slot_position
from formation_env.jit import serial_and_parallel

__all__ = [
    "MODE_QUEUED",
    "MODE_SETTLING",
    "MODE_SLOT",
    "MODE_WAITING",
    "OPEN_MARGIN",
    "REACH_MARGIN",
    "TeamChannel",
    "TeamConfig",
    "Trail",
    "slots_reachable",
    "team_references",
]

#: What a follower's desired point is: its slot laid along the trail (unchanged), the
#: slot narrowed or moved back along the trail (squeezed, queued), with the leader at
#: its goal the feasible slot or the way there along the trail, or none it can reach
#: straight from its reference now (the reference waits).
MODE_SLOT, MODE_QUEUED, MODE_SETTLING, MODE_WAITING = 0, 1, 2, 3
#: Half the base over which the trail's direction is measured [m] (a 0.1 m step of
#: positions measured to 2 cm would swing the direction by up to 0.3 rad).
_DIRECTION_BASE = 0.4
#: Step by which a desired point moves back along the trail to clear the ones placed [m].
_QUEUE_STEP = 0.1
#: At most this far back [m].
_QUEUE_REACH = 8.0
#: Team mates (and the leader) count as discs this much wider than their bodies on a
#: follower's way to its feasible slot: room for the governors of both [m].
_MATE_MARGIN = 0.15
#: Cell size and margin of the grid searched for a way to a feasible slot [m].
_GRID = 0.1
_GRID_PAD = 2.0
#: Lanes across the path are tried this far apart [m], and up to this many steps
#: farther out than the slot's own.
_LANE_STEP = 0.1
_LANE_WIDEN = 5
#: A reference that found no lane it can enter for this long is cut off from the team
#: (its follower in another room, behind a wall) and is led round the walls [s].
_CUT_OFF = 2.0
#: The team layer runs thread-parallel over worlds from this many on. A world costs it
#: 0.05–0.5 ms (lanes through doors, searches round walls; measured on the office
#: driven by the DES expert), far above a robot's share in the other controller
#: kernels (:data:`formation_env.jit.CONTROLLER_PARALLEL_MIN` robots): a launch pays from a few
#: worlds on (B = 128: 1.3–1.5x the env-steps/s on an idle 2-core machine).
_TEAM_PARALLEL_MIN = 16
#: A way is open where a disc this much wider than a robot's body passes [m].
OPEN_MARGIN = 0.05
#: A follower's way to its slot at the goal counts as comfortably open where a disc
#: this much wider than its body passes (:func:`slots_reachable`): a gap a few
#: centimetres wider than the body is open on the map, but not to a robot that tracks
#: a noisy measured pose behind a braking-distance governor [m].
REACH_MARGIN = 0.15


@dataclass(frozen=True, kw_only=True)
class TeamConfig:
    """Settings of the team layer.

    Attributes:
        spacing_margin: Desired points are at least 2 r + this apart [m].
        wall_margin: A slot's shift across the trail stops r + this short of a wall
            or obstacle [m].
        ref_margin: References are pushed out to r + this from walls and obstacles [m].
        ref_speed: A reference moves toward its desired point at up to this speed [m/s].
        lag_slow: The leader slows while the worst follower lags more than this [m].
        lag_stop: ... down to ``min_pace`` of its speed at this lag [m].
        min_pace: The slowest pace, as a fraction of the commanded speed [-].
        team_speed: Speed budget of the slots abreast of the leader [m/s].
        trail_spacing: Points of the leader's trail are this far apart [m].
        look_ahead: A slot's lane across the path must be free over this much of the
            path ahead of it [m].
        leash: A reference moves away from its follower only while it stays within
            this distance of it, in a straight free line [m].
    """

    spacing_margin: float = 0.3  # [m]
    wall_margin: float = 0.3  # [m]
    ref_margin: float = 0.15  # [m]
    ref_speed: float = 0.5  # [m/s]
    lag_slow: float = 0.6  # [m]
    lag_stop: float = 1.6  # [m]
    min_pace: float = 0.15  # [-]
    team_speed: float = 0.5  # [m/s]
    trail_spacing: float = 0.1  # [m]
    look_ahead: float = 1.5  # [m]
    leash: float = 1.0  # [m]

    def __post_init__(self) -> None:
        for name in (
            "spacing_margin",
            "wall_margin",
            "ref_margin",
            "ref_speed",
            "lag_slow",
            "lag_stop",
            "min_pace",
            "team_speed",
            "trail_spacing",
            "look_ahead",
            "leash",
        ):
            value = getattr(self, name)
            if not (
                isinstance(value, (int, float)) and np.isfinite(value) and value > 0.0
            ) or isinstance(value, bool):
                raise ValueError(f"TeamConfig.{name} must be finite and > 0, got {value!r}")
        if self.lag_stop <= self.lag_slow:
            raise ValueError(
                f"TeamConfig.lag_stop must be > lag_slow ({self.lag_slow}), got {self.lag_stop!r}"
            )
        if self.min_pace > 1.0:
            raise ValueError(f"TeamConfig.min_pace must be in (0, 1], got {self.min_pace!r}")


class TeamChannel:
    """The messages of one batch of teams (B worlds × N followers), as arrays.

    Attributes:
        pose: Followers' broadcast measured poses, shape (B, N, 3).
        vel: Their applied (v, ω), shape (B, N, 2).
        heard: Which followers broadcast this episode, shape (B, N).
        target: Reference points from the leader, world frame, shape (B, N, 2) [m].
        target_vel: Their velocities, shape (B, N, 2) [m/s].
        ref: The same points as slots ``(d*, β*)`` from the leader, shape (B, N, 2).
        desired: Where the references are heading, shape (B, N, 2) [m].
        mode: :data:`MODE_SLOT`, :data:`MODE_QUEUED` or :data:`MODE_SETTLING`, (B, N).
        rank: Queue order along the trail, front first, shape (B, N).
        lag: How far each follower lags: its distance to its reference, plus the
            reference's distance to where it should be beyond a leash, shape (B, N) [m].
        clear: Whether the straight way from each follower to its reference is free on
            the leader's map, shape (B, N).
        waited: How long each reference has found no lane it can enter, shape (B, N) [s].
        sent: Which worlds' leaders sent references this episode, shape (B,).
    """

    def __init__(self, num_worlds: int, slots: NDArray) -> None:
        B, N = num_worlds, len(slots)
        self.slots = np.asarray(slots, float)
        self.pose = np.zeros((B, N, 3))
        self.vel = np.zeros((B, N, 2))
        self.heard = np.zeros((B, N), dtype=bool)
        self.target = np.zeros((B, N, 2))
        self.target_vel = np.zeros((B, N, 2))
        self.ref = np.broadcast_to(self.slots[:, :2], (B, N, 2)).copy()
        self.desired = np.zeros((B, N, 2))
        self.mode = np.zeros((B, N), dtype=np.int64)
        self.rank = np.broadcast_to(np.arange(N), (B, N)).copy()
        self.lag = np.zeros((B, N))
        self.clear = np.zeros((B, N), dtype=bool)
        self.via = np.zeros((B, N, 2))  # the way to a feasible slot round an obstacle
        self.waited = np.zeros((B, N))
        self.sent = np.zeros(B, dtype=bool)
        self.fresh = np.ones(B, dtype=bool)

    def reset(self, worlds: NDArray | None = None) -> None:
        """Forget the messages of the given worlds (all by default)."""
        w = slice(None) if worlds is None else np.asarray(worlds)
        self.heard[w] = False
        self.sent[w] = False
        self.fresh[w] = True
        self.ref[w] = self.slots[:, :2]
        self.target_vel[w] = 0.0
        self.mode[w] = MODE_SLOT
        self.rank[w] = np.arange(len(self.slots))
        self.lag[w] = 0.0
        self.clear[w] = False
        self.waited[w] = 0.0
        for field in (self.pose, self.vel, self.target, self.desired, self.via):
            field[w] = 0.0


class Trail:
    """Each world's leader trail: its measured positions, ``spacing`` apart (a ring buffer).

    A new episode's trail starts as a straight line (``seed``) behind the leader's first
    pose, so that the formation starts rigid; at a sharp start (its plan leaves far off
    its first heading) the DES leader seeds it behind the way it will go instead.

    Args:
        num_worlds: B.
        length: Points kept.
        spacing: Distance between kept points [m].
    """

    def __init__(self, num_worlds: int, length: int = 200, spacing: float = 0.1) -> None:
        self.points = np.zeros((num_worlds, length, 2))
        self.count = np.zeros(num_worlds, dtype=np.int64)
        self.head = np.zeros(num_worlds, dtype=np.int64)
        self.spacing = spacing

    def reset(self, worlds: NDArray) -> None:
        self.count[worlds] = 0

    def seed(self, worlds: NDArray, pose: NDArray, length: ArrayLike = 6.0) -> None:
        """Start the trails of ``worlds`` as straight lines behind poses (k, 3).

        ``length`` (scalar or per world) [m]: keep it short of the first wall behind.
        """
        reach = np.broadcast_to(np.asarray(length, float), (len(worlds),))
        most = self.points.shape[1] - 1
        n = np.minimum((reach / self.spacing).astype(np.int64), most)
        steps = np.arange(most, -1, -1)  # oldest first
        back = np.minimum(steps[None], n[:, None]) * self.spacing
        heading = np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1)
        self.points[worlds] = pose[:, None, :2] - back[..., None] * heading[:, None]
        self.head[worlds] = most
        self.count[worlds] = n + 1

    def update(self, xy: NDArray) -> None:
        """Add each world's position when it is ``spacing`` from its newest point."""
        B, T = self.points.shape[:2]
        last = self.points[np.arange(B), self.head]
        add = (self.count == 0) | (np.linalg.norm(xy - last, axis=1) >= self.spacing)
        if add.any():
            w = np.flatnonzero(add)
            self.head[w] = np.where(self.count[w] == 0, 0, (self.head[w] + 1) % T)
            self.points[w, self.head[w]] = xy[w]
            self.count[w] = np.minimum(self.count[w] + 1, T)


@nb.njit(cache=True)
def _path_at(
    points: NDArray, count: int, head: int, plan: NDArray, n_plan: int, lx: float,
    ly: float, lth: float, arc: float,
) -> tuple[float, float]:  # fmt: skip
    """The team's path ``arc`` metres back from the leader at (lx, ly).

    Back (``arc > 0``) is the leader's trail, extended straight back beyond its oldest
    point; ahead (``arc < 0``) is its plan, the waypoints it has still to reach
    (``plan[:n_plan]``), extended along the last leg (along its heading without one).
    """
    if arc <= 0.0:
        px, py = lx, ly
        dx, dy = math.cos(lth), math.sin(lth)
        left = -arc
        for i in range(n_plan):
            qx, qy = plan[i, 0], plan[i, 1]
            seg = math.sqrt((qx - px) ** 2 + (qy - py) ** 2)
            if seg > 1e-9:
                dx, dy = (qx - px) / seg, (qy - py) / seg
                if seg >= left:
                    return px + left * dx, py + left * dy
                left -= seg
            px, py = qx, qy
        return px + left * dx, py + left * dy
    T = points.shape[0]
    px, py = lx, ly
    dx, dy = math.cos(lth), math.sin(lth)
    left = arc
    for i in range(count):
        q = (head - i) % T
        qx, qy = points[q, 0], points[q, 1]
        seg = math.sqrt((qx - px) ** 2 + (qy - py) ** 2)
        if seg > 1e-9:
            dx, dy = (px - qx) / seg, (py - qy) / seg
            if seg >= left:
                u = left / seg
                return px + u * (qx - px), py + u * (qy - py)
            left -= seg
        px, py = qx, qy
    return px - left * dx, py - left * dy


@nb.njit(cache=True)
def _lay(
    points: NDArray, count: int, head: int, plan: NDArray, n_plan: int, lx: float,
    ly: float, lth: float, arc: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """The path point ``arc`` back and the path's unit direction of travel there.

    The direction is the chord over ``±_DIRECTION_BASE`` of the path, which averages
    out the noise of the measured positions the trail was laid from.
    """
    px, py = _path_at(points, count, head, plan, n_plan, lx, ly, lth, arc)
    ax, ay = _path_at(points, count, head, plan, n_plan, lx, ly, lth, arc - _DIRECTION_BASE)
    bx, by = _path_at(points, count, head, plan, n_plan, lx, ly, lth, arc + _DIRECTION_BASE)
    dx, dy = ax - bx, ay - by
    n = math.sqrt(dx * dx + dy * dy)
    if n < 1e-9:
        return px, py, math.cos(lth), math.sin(lth)
    return px, py, dx / n, dy / n


@nb.njit(cache=True)
def _lane_points(
    points: NDArray, count: int, head: int, plan: NDArray, n_plan: int, lx: float,
    ly: float, lth: float, arc: float, look: float, out: NDArray,
) -> int:  # fmt: skip
    """The path points 0.25 m apart from ``arc`` over ``look`` ahead, with the path's
    direction at each (rows ``[x, y, dx, dy]`` of ``out``; their count returned):
    computed once per arc for every lane across it."""
    k = 0
    ahead = 0.0
    while ahead <= look + 1e-9 and k < out.shape[0]:
        px, py, dx, dy = _lay(points, count, head, plan, n_plan, lx, ly, lth, arc - ahead)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = px, py, dx, dy
        k += 1
        ahead += 0.25
    return k


@nb.njit(cache=True)
def _lane_free_at(
    lane: NDArray, k: int, shift: float, sx: float, sy: float, segments: NDArray,
    circles: NDArray, body: float, radius: float,
) -> bool:  # fmt: skip
    """Whether the lane ``shift`` across the path (left positive) is free over the
    path points of :func:`_lane_points`.

    The lane is the line of points at ``shift`` across the path. It is free when a
    disc of ``body`` fits at each of its points, a robot can drive straight between
    consecutive ones, and from (sx, sy) onto the first: a lane that leads through a
    wall into the next room, or behind an obstacle the way in from (sx, sy) is
    blocked by, is not.
    """
    prev_x, prev_y = sx, sy
    for i in range(k):
        px, py, dx, dy = lane[i, 0], lane[i, 1], lane[i, 2], lane[i, 3]
        qx, qy = px - dy * shift, py + dx * shift
        if not _clear_of(qx, qy, segments, circles, body):
            return False
        if not _passable(prev_x, prev_y, qx, qy, segments, circles, radius):
            return False
        prev_x, prev_y = qx, qy
    return True


@nb.njit(cache=True)
def _clear_of(x: float, y: float, segments: NDArray, circles: NDArray, body: float) -> bool:
    """Whether (x, y) is at least ``body`` from every wall and circle surface.

    A wall or circle whose bounding box, grown by ``body``, leaves out (x, y) is
    farther than ``body`` and is skipped before any distance is computed (exact: the
    distance is at least the gap along either axis).
    """
    for j in range(segments.shape[0]):
        s = segments[j]
        if (
            x < min(s[0], s[2]) - body or x > max(s[0], s[2]) + body
            or y < min(s[1], s[3]) - body or y > max(s[1], s[3]) + body
        ):  # fmt: skip
            continue
        if _to_segment(x, y, s[0], s[1], s[2], s[3]) < body:
            return False
    for j in range(circles.shape[0]):
        reach = circles[j, 2] + body
        if abs(x - circles[j, 0]) > reach or abs(y - circles[j, 1]) > reach:
            continue
        if math.hypot(x - circles[j, 0], y - circles[j, 1]) - circles[j, 2] < body:
            return False
    return True


@nb.njit(cache=True)
def _trail_progress(
    points: NDArray, count: int, head: int, lx: float, ly: float, fx: float, fy: float
) -> float:
    """Arc length from the leader back to the trail point nearest to f [m]."""
    T = points.shape[0]
    px, py = lx, ly
    acc, best, best_arc = 0.0, (fx - lx) ** 2 + (fy - ly) ** 2, 0.0
    for i in range(count):
        q = (head - i) % T
        qx, qy = points[q, 0], points[q, 1]
        acc += math.sqrt((qx - px) ** 2 + (qy - py) ** 2)
        d = (fx - qx) ** 2 + (fy - qy) ** 2
        if d < best:
            best, best_arc = d, acc
        px, py = qx, qy
    return best_arc


@nb.njit(cache=True)
def _push_free(
    x: float, y: float, segments: NDArray, circles: NDArray, body: float
) -> tuple[float, float]:
    """(x, y) pushed out along the normals to ``body`` from walls and circles it is nearer."""
    for _ in range(4):  # bounded: corners take a few passes
        moved = False
        for j in range(segments.shape[0]):
            s = segments[j]
            ex, ey = s[2] - s[0], s[3] - s[1]
            ll = ex * ex + ey * ey
            u = ((x - s[0]) * ex + (y - s[1]) * ey) / ll if ll > 1e-12 else 0.0
            u = min(1.0, max(0.0, u))
            dx, dy = x - s[0] - u * ex, y - s[1] - u * ey
            d = math.sqrt(dx * dx + dy * dy)
            if 1e-9 < d < body:
                x, y = x + dx / d * (body - d), y + dy / d * (body - d)
                moved = True
        for j in range(circles.shape[0]):
            dx, dy = x - circles[j, 0], y - circles[j, 1]
            d = math.sqrt(dx * dx + dy * dy)
            need = circles[j, 2] + body
            if 1e-9 < d < need:
                x, y = x + dx / d * (need - d), y + dy / d * (need - d)
                moved = True
        if not moved:
            break
    return x, y


@nb.njit(cache=True)
def _passable(
    ax: float, ay: float, bx: float, by: float, segments: NDArray, circles: NDArray,
    radius: float,
) -> bool:  # fmt: skip
    """Whether a disc of ``radius`` can drive straight from a to b past walls and circles.

    Walls and circles whose bounding boxes are farther than the clearance from a-b's
    along either axis are skipped (exact, as in :func:`_clear_of`).
    """
    clear = radius + OPEN_MARGIN
    lo_x, hi_x = min(ax, bx) - clear, max(ax, bx) + clear
    lo_y, hi_y = min(ay, by) - clear, max(ay, by) + clear
    for j in range(segments.shape[0]):
        s = segments[j]
        if (
            max(s[0], s[2]) < lo_x or min(s[0], s[2]) > hi_x
            or max(s[1], s[3]) < lo_y or min(s[1], s[3]) > hi_y
        ):  # fmt: skip
            continue
        if _segment_gap(ax, ay, bx, by, s) < clear:
            return False
    for j in range(circles.shape[0]):
        cx, cy, cr = circles[j, 0], circles[j, 1], circles[j, 2]
        if cx + cr < lo_x or cx - cr > hi_x or cy + cr < lo_y or cy - cr > hi_y:
            continue
        if _to_segment(cx, cy, ax, ay, bx, by) < cr + clear:
            return False
    return True


@nb.njit(cache=True)
def _segment_gap(ax: float, ay: float, bx: float, by: float, s: NDArray) -> float:
    """Distance between segment AB and wall segment s (0 when they meet)."""
    x1, y1, x2, y2 = s[0], s[1], s[2], s[3]
    if _crosses(ax, ay, bx, by, x1, y1, x2, y2):
        return 0.0
    d = min(_to_segment(x1, y1, ax, ay, bx, by), _to_segment(x2, y2, ax, ay, bx, by))
    return min(d, _to_segment(ax, ay, x1, y1, x2, y2), _to_segment(bx, by, x1, y1, x2, y2))


@nb.njit(cache=True)
def _rigid(lx: float, ly: float, lth: float, ox: float, oy: float) -> tuple[float, float]:
    """The rigid slot (ox, oy) in the leader's frame as a world point."""
    c, s = math.cos(lth), math.sin(lth)
    return lx + c * ox - s * oy, ly + s * ox + c * oy


@nb.njit(cache=True)
def _clashes(x: float, y: float, placed: NDArray, n: int, apart: float) -> bool:
    for j in range(n):
        if (x - placed[j, 0]) ** 2 + (y - placed[j, 1]) ** 2 < apart * apart:
            return True
    return False


@nb.njit(cache=True)
def _via(
    qx: float, qy: float, cx: float, cy: float, ax: float, ay: float, segments: NDArray,
    circles: NDArray, radius: float, margin: float = OPEN_MARGIN,
) -> tuple[float, float, bool]:  # fmt: skip
    """The farthest point, on a shortest grid path from q to c round walls and circles,
    that a robot of ``radius`` can drive to straight from q.

    Breadth-first search over a grid of ``_GRID`` metres about q, c and a (the leader:
    the way may lead round it; ``_GRID_PAD`` metres of margin), 8-connected, over the
    cells a disc of ``radius + margin`` fits in.

    Returns:
        ``(x, y, found)``: q itself and False when c cannot be reached.
    """
    x0 = min(qx, cx, ax) - _GRID_PAD
    y0 = min(qy, cy, ay) - _GRID_PAD
    nx = int((max(qx, cx, ax) + _GRID_PAD - x0) / _GRID) + 1
    ny = int((max(qy, cy, ay) + _GRID_PAD - y0) / _GRID) + 1
    clear = radius + margin
    # whether a cell is free, computed when the search first reaches it (-1: not yet)
    free = np.full((nx, ny), -1, dtype=np.int8)
    si = min(max(int((qx - x0) / _GRID + 0.5), 0), nx - 1)
    sj = min(max(int((qy - y0) / _GRID + 0.5), 0), ny - 1)
    gi = min(max(int((cx - x0) / _GRID + 0.5), 0), nx - 1)
    gj = min(max(int((cy - y0) / _GRID + 0.5), 0), ny - 1)
    free[si, sj] = 1  # the robot's own cell, and its goal
    free[gi, gj] = 1
    parent = np.full(nx * ny, -1, dtype=np.int64)
    queue = np.empty(nx * ny, dtype=np.int64)
    start, goal = si * ny + sj, gi * ny + gj
    parent[start] = start
    queue[0] = start
    head, tail = 0, 1
    while head < tail and parent[goal] < 0:
        cell = queue[head]
        head += 1
        ci, cj = cell // ny, cell % ny
        for di in range(-1, 2):
            for dj in range(-1, 2):
                ni, nj = ci + di, cj + dj
                if not (0 <= ni < nx and 0 <= nj < ny):
                    continue
                if free[ni, nj] < 0:
                    free[ni, nj] = _clear_of(
                        x0 + ni * _GRID, y0 + nj * _GRID, segments, circles, clear
                    )  # fmt: skip
                if free[ni, nj] == 1:
                    n = ni * ny + nj
                    if parent[n] < 0:
                        parent[n] = cell
                        queue[tail] = n
                        tail += 1
    if parent[goal] < 0:
        return qx, qy, False
    # walk back from the goal; keep the cell nearest the goal seen straight from q
    best_x, best_y = cx, cy
    cell, first = goal, goal
    while cell != start:
        px, py = x0 + (cell // ny) * _GRID, y0 + (cell % ny) * _GRID
        if _passable(qx, qy, px, py, segments, circles, radius):
            best_x, best_y = px, py
            break
        first = cell
        cell = parent[cell]
    if cell == start:  # none seen straight from q: the next cell on the way
        best_x, best_y = x0 + (first // ny) * _GRID, y0 + (first % ny) * _GRID
    return best_x, best_y, True


def slots_reachable(
    team: NDArray, heard: NDArray, rank: NDArray, leader: NDArray, slots: NDArray,
    segments: NDArray, circles: NDArray, radius: float, margin: float = REACH_MARGIN,
) -> bool:  # fmt: skip
    """Whether the heard followers (positions ``team`` (N, 2)), settling in their queue
    order (``rank``, the channel's), can each reach its slot (``slots`` (N, 2)) round
    walls, circles (K, 3), the leader at ``leader`` and the followers settled before
    it: no slot boxes a later one in. One grid search (:func:`_via`) per follower, over
    the cells a disc of ``radius + margin`` fits in."""
    segs = np.ascontiguousarray(segments, float).reshape(-1, 4)
    circ = np.asarray(circles, float).reshape(-1, 3)
    order = [k for k in np.argsort(rank, kind="stable") if heard[k]]
    for i, k in enumerate(order):
        others = np.zeros((i + 1, 3))
        others[0, :2], others[1:, :2] = leader, slots[order[:i]]
        # one it stands in already shrinks to clear it, as on the way (_team_references)
        gap = np.hypot(*(others[:, :2] - team[k]).T) - radius - 0.06
        others[:, 2] = np.maximum(np.minimum(radius + _MATE_MARGIN, gap), 0.0)
        _, _, found = _via(
            team[k, 0], team[k, 1], slots[k, 0], slots[k, 1], leader[0], leader[1], segs,
            np.concatenate([circ, others]), radius, margin,
        )  # fmt: skip
        if not found:
            return False
    return True


@nb.njit(cache=True)
def _place(
    points: NDArray, count: int, head: int, plan: NDArray, n_plan: int, lx: float,
    ly: float, lth: float, ox: float, oy: float, look: float, sx: float, sy: float,
    segments: NDArray, circles: NDArray, body: float, radius: float, placed: NDArray,
    n_placed: int, apart: float,
) -> tuple[float, float, int]:  # fmt: skip
    """A follower's desired point: its slot (ox, oy) laid along the path, made feasible.

    From the slot's own place back and forth along the path (``_QUEUE_STEP`` at a
    time, up to ``_QUEUE_REACH``, back first), the first lane across the path,
    nearest the slot's first (on
    its side of the path, up to ``_LANE_WIDEN`` steps farther out), whose point is
    clear of the ``placed`` ones and which is free and can be entered straight from
    (sx, sy) (:func:`_lane_free_at`).

    Returns:
        ``(x, y, found)``: found 1 for the slot itself, 2 for another place, 0 for none.
    """
    sign = 1.0 if oy >= 0.0 else -1.0
    lanes = int(abs(oy) / _LANE_STEP) + 1
    lane = np.empty((int(look / 0.25) + 2, 4))
    for n in range(2 * int(_QUEUE_REACH / _QUEUE_STEP) + 1):
        # the slot's place, then alternately one step back and one forward
        arc = -ox + (n + 1) // 2 * _QUEUE_STEP * (1.0 if n % 2 == 1 else -1.0)
        if arc < min(-ox, 0.0) - 1e-9:  # never ahead of the leader unless the slot is
            continue
        px, py, dx, dy = _lay(points, count, head, plan, n_plan, lx, ly, lth, arc)
        k = -1  # the lane points of this arc, computed at the first lane checked
        for m in range(2 * max(lanes, _LANE_WIDEN) + 1):
            # the slot's lane, then alternately one farther in and one farther out
            step = (m + 1) // 2
            out = m % 2 == 0 and m > 0
            if out and step > _LANE_WIDEN:
                continue
            width = abs(oy) + step * _LANE_STEP if out else abs(oy) - step * _LANE_STEP
            if width < -1e-9:
                continue
            shift = sign * max(width, 0.0)
            cx, cy = px - dy * shift, py + dx * shift
            if _clashes(cx, cy, placed, n_placed, apart):
                continue
            if k < 0:
                k = _lane_points(points, count, head, plan, n_plan, lx, ly, lth, arc, look,
                                 lane)  # fmt: skip
            if _lane_free_at(lane, k, shift, sx, sy, segments, circles, body, radius):
                return cx, cy, 1 if (m == 0 and n == 0) else 2
    return sx, sy, 0


def _team_references(
    leader: NDArray,
    slots: NDArray,
    fpose: NDArray,
    heard: NDArray,
    trail_pts: NDArray,
    trail_count: NDArray,
    trail_head: NDArray,
    plan: NDArray,
    n_plan: NDArray,
    segments: NDArray,
    circles: NDArray,
    feasible: NDArray,
    stopped: NDArray,
    offsets: NDArray,
    prm: NDArray,
    fresh: NDArray,
    rank: NDArray,
    mode: NDArray,
    desired: NDArray,
    target: NDArray,
    target_vel: NDArray,
    ref: NDArray,
    lag: NDArray,
    clear: NDArray,
    via: NDArray,
    waited: NDArray,
) -> None:
    """The leader's references for every follower of every world (in place).

    Args:
        leader: Leaders' measured poses, shape (B, 3).
        slots: Nominal slots (d, β, θ), shape (N, 3).
        fpose, heard: Followers' broadcast poses (B, N, 3) and whether they broadcast.
        trail_pts, trail_count, trail_head: The leaders' trails (:class:`Trail`).
        plan, n_plan: The waypoints each leader has still to reach, (B, W, 2) and
            their counts (B,).
        segments, circles: Walls (S, 4), circles per world (B, K, 3).
        feasible: The followers' feasible slots around the leader (B, N, 2) [m].
        stopped: Worlds whose leader is at its goal, shape (B,).
        offsets: Candidate offsets of via points, nearest first, shape (V, 2) [m].
        prm: ``[radius, spacing_margin, wall_margin, ref_margin, ref_speed, dt,
            look_ahead, leash]``.
        fresh: Worlds whose references start on their desired points (B,).
        rank, mode, desired, target, target_vel, ref, lag, clear, via, waited: The
            channel's fields, updated (:class:`TeamChannel`).
    """
    radius, gap, wall_margin, ref_margin, ref_speed, dt, look, leash = (
        prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7],
    )  # fmt: skip
    apart = 2.0 * radius + gap
    body = radius + wall_margin
    step = ref_speed * dt
    B, N = fpose.shape[0], fpose.shape[1]
    for b in nb.prange(B):
        lx, ly, lth = leader[b, 0], leader[b, 1], leader[b, 2]
        cnt, hd, pts, circ = trail_count[b], trail_head[b], trail_pts[b], circles[b]
        wp, nw = plan[b], n_plan[b]
        # queue order: the slots' order along the path, front first (ties: by index)
        key = np.empty(N)
        for k in range(N):
            key[k] = -slots[k, 0] * math.cos(slots[k, 1]) + 1e-6 * k
        order = np.argsort(key)
        placed = np.empty((N + 1, 2))
        placed[0, 0], placed[0, 1] = lx, ly
        for q in range(N):
            k = order[q]
            rank[b, k] = q
            ox = slots[k, 0] * math.cos(slots[k, 1])
            oy = slots[k, 0] * math.sin(slots[k, 1])
            rx, ry = target[b, k, 0], target[b, k, 1]
            # lanes are entered from the reference (at the start: from the follower)
            sx, sy = rx, ry
            if fresh[b]:
                sx, sy = fpose[b, k, 0], fpose[b, k, 1]
                if not heard[b, k]:
                    sx, sy = _rigid(lx, ly, lth, ox, oy)
            queued = False
            if stopped[b]:
                cx, cy = feasible[b, k, 0], feasible[b, k, 1]
                mode[b, k] = MODE_SETTLING
                # from where the follower is (else its reference)
                qx, qy = (fpose[b, k, 0], fpose[b, k, 1]) if heard[b, k] else (rx, ry)
                # the team mates, where they are, are obstacles on the way there too; a
                # mate already nearer than its margin shrinks to just clear q (the way
                # away from it stays open: two close mates must not lock each other)
                K = circ.shape[0]
                around = np.empty((K + N + 1, 3))
                around[:K] = circ
                for j in range(N + 1):
                    if j == N:  # and the leader
                        mx, my = lx, ly
                    elif j == k or not heard[b, j]:
                        mx, my = 1e9, 1e9
                    else:
                        mx, my = fpose[b, j, 0], fpose[b, j, 1]
                    gap = math.hypot(qx - mx, qy - my) - radius - 0.06
                    around[K + j, 0], around[K + j, 1] = mx, my
                    around[K + j, 2] = max(min(radius + _MATE_MARGIN, gap), 0.0)
                if not fresh[b] and not _passable(qx, qy, cx, cy, segments, around, radius):
                    # not straight there: by the via point nearest it that is straight
                    # on the way (kept while it serves)
                    vx, vy = via[b, k, 0], via[b, k, 1]
                    if not (
                        _passable(qx, qy, vx, vy, segments, around, radius)
                        and _passable(vx, vy, cx, cy, segments, around, radius)
                    ):
                        kx, ky = vx, vy
                        vx, vy, open_ = _via(qx, qy, cx, cy, lx, ly, segments, around, radius)
                        if not open_:  # mates in the way: the way round the map only,
                            for j in range(N):  # queued behind them (below), kept
                                around[K + j, 2] = 0.0  # while it serves
                            vx, vy = kx, ky
                            if not (
                                _passable(qx, qy, vx, vy, segments, around, radius)
                                and _passable(vx, vy, cx, cy, segments, around, radius)
                            ):
                                vx, vy, _ = _via(qx, qy, cx, cy, lx, ly, segments, around,
                                                 radius)  # fmt: skip
                            queued = True
                        via[b, k, 0], via[b, k, 1] = vx, vy
                    cx, cy = vx, vy
            else:
                cx, cy, found = _place(
                    pts, cnt, hd, wp, nw, lx, ly, lth, ox, oy, look, sx, sy, segments,
                    circ, body, radius, placed, q + 1, apart,
                )  # fmt: skip
                mode[b, k] = MODE_SLOT if found == 1 else MODE_QUEUED
                waited[b, k] = waited[b, k] + dt if found == 0 else 0.0
                if found == 0:  # no free lane it can enter: the reference waits
                    cx, cy = sx, sy
                    mode[b, k] = MODE_WAITING
                    if heard[b, k] and waited[b, k] >= _CUT_OFF:
                        # cut off (another room, behind a wall): toward its feasible
                        # slot round the walls, from where its follower is
                        cx, cy, _ = _via(
                            fpose[b, k, 0], fpose[b, k, 1], feasible[b, k, 0],
                            feasible[b, k, 1], lx, ly, segments, circ, radius,
                        )  # fmt: skip
            placed[q + 1, 0], placed[q + 1, 1] = cx, cy
            desired[b, k, 0], desired[b, k, 1] = cx, cy
            # the reference moves toward it through free space
            if fresh[b]:
                nx_, ny_ = cx, cy
            else:
                ex, ey = cx - rx, cy - ry
                e = math.sqrt(ex * ex + ey * ey)
                if e > step:
                    ex, ey = ex * step / e, ey * step / e
                nx_, ny_ = _push_free(rx + ex, ry + ey, segments, circ, radius + ref_margin)
                if heard[b, k]:  # on a leash: within reach, straight, of its follower
                    fx, fy = fpose[b, k, 0], fpose[b, k, 1]
                    far = math.hypot(nx_ - fx, ny_ - fy)
                    closer = far < math.hypot(rx - fx, ry - fy)
                    within = far <= leash and _passable(fx, fy, nx_, ny_, segments, circ,
                                                        radius)  # fmt: skip
                    if not (closer or within):
                        nx_, ny_ = rx, ry
                if queued:  # no nearer than ``apart`` to a mate it closes on
                    for j in range(N):
                        if j != k and heard[b, j]:
                            mx, my = fpose[b, j, 0], fpose[b, j, 1]
                            near = math.hypot(nx_ - mx, ny_ - my)
                            if near < apart and near < math.hypot(rx - mx, ry - my):
                                nx_, ny_ = rx, ry
            target_vel[b, k, 0] = 0.0 if fresh[b] else (nx_ - rx) / dt
            target_vel[b, k, 1] = 0.0 if fresh[b] else (ny_ - ry) / dt
            target[b, k, 0], target[b, k, 1] = nx_, ny_
            c, s = math.cos(lth), math.sin(lth)
            ux, uy = c * (nx_ - lx) + s * (ny_ - ly), -s * (nx_ - lx) + c * (ny_ - ly)
            ref[b, k, 0] = math.sqrt(ux * ux + uy * uy)
            ref[b, k, 1] = math.atan2(uy, ux)
            lag[b, k] = 0.0
            clear[b, k] = False
            if heard[b, k]:
                fx, fy = fpose[b, k, 0], fpose[b, k, 1]
                # behind its reference, and the reference more than a leash behind
                # where it should be (a reference being moved is not a lag)
                gx, gy = cx, cy
                if mode[b, k] == MODE_WAITING:
                    px, py, dx, dy = _lay(pts, cnt, hd, wp, nw, lx, ly, lth, -ox)
                    gx, gy = px - dy * oy, py + dx * oy
                behind = math.hypot(nx_ - gx, ny_ - gy)
                lag[b, k] = math.hypot(fx - nx_, fy - ny_) + max(behind - leash, 0.0)
                clear[b, k] = _passable(fx, fy, nx_, ny_, segments, circ, radius)


_team_serial, _team_parallel = serial_and_parallel(_team_references)


def team_references(
    leader: NDArray,
    slots: NDArray,
    channel: TeamChannel,
    trail: Trail,
    plan: tuple[NDArray, NDArray],
    segments: NDArray,
    circles: NDArray,
    rooms: NDArray,
    doors: NDArray,
    radius: float,
    config: TeamConfig,
    dt: float,
    stopped: NDArray,
    settle: NDArray | None = None,
) -> NDArray:
    """Compute and send every world's references (see the module docstring).

    Args:
        leader: Leaders' measured poses, shape (B, 3).
        slots: Nominal slots, shape (N, 3).
        channel: The team channel (read: the followers' broadcasts; written: the
            references).
        trail: The leaders' trails.
        plan: ``(waypoints (B, W, 2), counts (B,))``: the waypoints each leader has
            still to reach.
        segments, circles: Walls (S, 4) and circles per world (B, K, 3).
        rooms, doors: The map's rooms (R, 4) and doorways (D, 4)
            (:func:`formation_env.geometry.feasible_slots`).
        radius: Robot radius [m].
        config: Team settings.
        dt: Control period [s].
        stopped: Worlds whose leader is at its goal, shape (B,).
        settle: The pose the feasible slots are laid from (B, 3), default ``leader``:
            at its goal, the leader's pose once it has turned to its final heading.

    Returns:
        The reference points in the world frame, shape (B, N, 2) [m].
    """
    c, ch = config, channel
    B = ch.pose.shape[0]
    waypoints, n_plan = plan
    base = leader if settle is None else settle
    nominal = slot_position(base[:, None], slots[None])
    feasible, _ = feasible_slots(
        np.broadcast_to(base[:, None, :2], nominal.shape), nominal, segments, circles,
        None, radius, rooms=rooms, doors=doors,
    )  # fmt: skip
    kernel = _team_parallel if B >= _TEAM_PARALLEL_MIN else _team_serial
    kernel(
        np.ascontiguousarray(leader, float),
        np.ascontiguousarray(slots, float),
        ch.pose,
        ch.heard,
        trail.points,
        trail.count,
        trail.head,
        np.ascontiguousarray(waypoints, float),
        np.ascontiguousarray(n_plan, dtype=np.int64),
        np.ascontiguousarray(segments, float).reshape(-1, 4),
        np.ascontiguousarray(circles, float),
        feasible,
        np.ascontiguousarray(stopped, dtype=np.bool_),
        _OFFSETS,
        np.array(
            [
                radius,
                c.spacing_margin,
                c.wall_margin,
                c.ref_margin,
                c.ref_speed,
                dt,
                c.look_ahead,
                c.leash,
            ]
        ),
        ch.fresh,
        ch.rank,
        ch.mode,
        ch.desired,
        ch.target,
        ch.target_vel,
        ch.ref,
        ch.lag,
        ch.clear,
        ch.via,
        ch.waited,
    )
    ch.sent[:] = True
    ch.fresh[:] = False
    return ch.target
