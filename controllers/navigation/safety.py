"""A braking-distance speed governor from the sonar ring, for every DES expert.

The thesis's behaviours assume the obstacle in front is the one the DES is handling;
a door frame between two cones, a second robot or a wall behind a reversing follower
is not. The governor bounds the forward and backward speed so that the robot can
always stop before its circular body (radius R) reaches any echo, whatever behaviour
commanded the speed:

1. **Echoes.** A reading at the sonar's minimum range means "this close or closer":
   it counts as an echo at the mount itself. Otherwise the echo is at
   ``m_i + r_i (cos φ_i, sin φ_i)`` (mount m_i, axis φ_i), with lateral uncertainty
   ``r_i sin c`` (the object may lie anywhere across the cone of half-width c).
2. **Memory.** 16 cones leave blind sectors beside the body (between the 90° and the
   130° sonars): a door jamb seen a moment ago can sit there unseen. :class:`EchoMemory`
   keeps the *static* echoes of the last few steps in the world frame, and the
   governor uses them all, re-expressed in the robot's current frame. Echoes on a
   moving robot whose position the expert knows (the leader, a team mate) are not
   remembered: they would stay behind as phantom obstacles where the robot was.
3. **Free travel.** Driving straight, the body touches an echo (x, y) after
   ``x − √((R + g)² − y'²)``, where ``y'`` is |y| shrunk by the echo's uncertainty and
   the echo is in the swept band ``y' < R + g``; ahead is the least over echoes with
   x > 0, astern over x < 0. While braking the robot keeps turning, by up to
   δ = ω (|v|/a_max + dt): the travel is the least over headings sampled from 0 to δ
   (a conservative stand-in for the arc).
4. **Bound.** Each robot claims only a ``share`` of the free travel f (½: a governed
   robot coming the other way claims the rest). An echo on a robot receding at u
   along the direction of travel adds that robot's own braking distance
   ``u²/(2 a_max)`` to f (it cannot stop sooner than that). From speed v the robot
   stops within ``v²/(2 a_max)`` after reacting one control period late, so ``v`` is
   bounded by the root of ``v²/(2 a_max) + v dt = share·f + u²/(2 a_max)``, and by
   k times that right-hand side near contact so that the bound goes to zero smoothly.

The governor never limits ω: turning in place cannot bring a circular body into
contact, so a governed robot can always turn away. A turn can still outrun braking:
from speed u the robot reaches no less than ``u − a_max dt`` in one step, and a bound
below that (the turn swept an echo into the band) comes too late; the DES follower
expert can then hold its heading for the step (``hold_heading`` of
:class:`~controllers.navigation.follower.FollowerConfig`). The governor of a whole batch
is one compiled call (:meth:`EchoMemory.govern`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.state import check_positive
from formation_env.jit import CONTROLLER_PARALLEL_MIN, serial_and_parallel
from formation_env.robot import P3AT_SONARS

__all__ = [
    "EchoMemory", "Governor", "check_memory_steps", "echoes", "free_travel", "govern_speed",
]  # fmt: skip

_CONE_HALF_WIDTH = np.radians(7.5)
_HEADINGS = 4  # directions sampled between 0 and the turn expected while braking


@dataclass(frozen=True)
class Governor:
    """The settings of the speed governor (the law of this module's docstring).

    Args:
        radius: Robot body radius R [m].
        a_max: Braking deceleration [m/s²].
        dt: Control period: the reaction delay [s].
        gain: Bound ``|v| ≤ gain · share · free`` near contact [1/s].
        gap: Clearance g kept around the body [m].
        share: Fraction of the free travel this robot may use: an echo may be another
            robot braking toward it, and two governed robots split the gap between
            them (reciprocal responsibility; 1 for a world of static obstacles).

    Raises:
        ValueError: a setting that is not finite and > 0, or ``share`` above 1, named.
    """

    radius: float
    a_max: float
    dt: float
    gain: float = 1.0
    gap: float = 0.05
    share: float = 0.5

    def __post_init__(self) -> None:
        check_positive(self, "radius", "a_max", "dt", "gain", "gap", "share")
        if self.share > 1.0:
            raise ValueError(f"Governor.share must be <= 1 (a fraction), got {self.share!r}")

    def params(self, static_share: float | None = None) -> tuple[float, ...]:
        """``[radius, a_max, dt, gain, gap, share, static_share]`` of :func:`_govern`
        (``static_share``: the share of the remembered echoes, default ``share``)."""
        static = self.share if static_share is None else static_share
        return (self.radius, self.a_max, self.dt, self.gain, self.gap, self.share, static)


def echoes(
    ranges: ArrayLike, max_range: float, min_range: float
) -> tuple[NDArray, NDArray, NDArray]:
    """Echo points in the robot frame, their lateral uncertainty and validity.

    Args:
        ranges: Sonar ranges, shape (..., 16) [m]; ``max_range`` means no echo.
        max_range: "No echo" range [m].
        min_range: Shortest measurable range: a reading at or below it is an echo at
            the mount [m].

    Returns:
        ``(points (..., 16, 2), uncertainty (..., 16), valid (..., 16))`` [m].
    """
    raw = np.asarray(ranges, float)
    r = np.where(raw <= min_range + 1e-6, 0.0, raw)
    mx, my, mh = P3AT_SONARS[:, 0], P3AT_SONARS[:, 1], P3AT_SONARS[:, 2]
    pts = np.stack([mx + r * np.cos(mh), my + r * np.sin(mh)], -1)
    return pts, r * np.sin(_CONE_HALF_WIDTH), raw < max_range - 1e-6


# ---------------------------------------------------------------------- compiled core
_MOUNT_COS, _MOUNT_SIN = np.cos(P3AT_SONARS[:, 2]), np.sin(P3AT_SONARS[:, 2])
_CONE_SIN = np.sin(_CONE_HALF_WIDTH)


@nb.njit(cache=True)
def _store(
    pose: NDArray, c: NDArray, s: NDArray, ranges: NDArray, moving: NDArray, at_mount: float,
    no_echo: float, k: int, points: NDArray, uncertainty: NDArray, valid: NDArray,
) -> None:  # fmt: skip
    """Write the echoes of M robots (:func:`echoes`, world frame) into slot k of the memory.

    ``c``, ``s``: cos and sin of the headings (M,); readings at or below ``at_mount`` are
    at the mount, none at or beyond ``no_echo``.
    """
    for m in range(pose.shape[0]):
        x, y = pose[m, 0], pose[m, 1]
        for i in range(16):
            raw = ranges[m, i]
            r = 0.0 if raw <= at_mount else raw
            lx = P3AT_SONARS[i, 0] + r * _MOUNT_COS[i]
            ly = P3AT_SONARS[i, 1] + r * _MOUNT_SIN[i]
            points[m, k, i, 0] = x + c[m] * lx - s[m] * ly
            points[m, k, i, 1] = y + s[m] * lx + c[m] * ly
            uncertainty[m, k, i] = r * _CONE_SIN
            valid[m, k, i] = raw < no_echo and not moving[m, i]


@nb.njit(cache=True)
def _stop_bound(free: float, a_max: float, dt: float, gain: float) -> float:
    """The largest v with ``v²/(2a) + v dt <= free``, and ``<= gain · free``."""
    stop = -a_max * dt + math.sqrt((a_max * dt) ** 2 + 2.0 * a_max * max(free, 0.0))
    return min(stop, gain * free)


@nb.njit(cache=True)
def _scan(
    x: float,
    y: float,
    th: float,
    pts: NDArray,
    unc: NDArray,
    valid: NDArray,
    credit: NDArray,
    use_credit: bool,
    reach: float,
    turn: float,
    share: float,
    a_max: float,
    ahead: float,
    astern: float,
    beyond: float,
) -> tuple[float, float]:
    """Fold echoes (world frame) into the usable travel ``(ahead, astern)`` [m].

    An echo whose usable travel is surely more than ``beyond`` is skipped (it cannot
    bind the speed); the result is exact below ``beyond``.
    """
    # the headings from 0 to the turn (without a turn they coincide: one is enough)
    headings = _HEADINGS if turn != 0.0 else 1
    step = _HEADINGS - 1
    d = (th + turn * 0 / step, th + turn * 1 / step, th + turn * 2 / step, th + turn * 3 / step)
    cs = (math.cos(d[0]), math.cos(d[1]), math.cos(d[2]), math.cos(d[3]))
    sn = (math.sin(d[0]), math.sin(d[1]), math.sin(d[2]), math.sin(d[3]))
    for p in range(pts.shape[0]):
        if not valid[p]:
            continue
        dx, dy = pts[p, 0] - x, pts[p, 1] - y
        # in the swept band at any heading, the echo lies at least √(ρ² − (reach + unc)²)
        # ahead or astern: its travel is at least share · (that − reach)
        rho2, band = dx * dx + dy * dy, reach + unc[p]
        if rho2 > band * band and share * (math.sqrt(rho2 - band * band) - reach) > beyond:
            continue
        u = credit[p] if use_credit else 0.0
        for h in range(headings):
            c, s = cs[h], sn[h]
            ex = c * dx + s * dy  # the echo in the frame turned by δ
            ey = -s * dx + c * dy
            lat = max(abs(ey) - unc[p], 0.0)
            if lat >= reach:
                continue
            depth = math.sqrt(reach * reach - lat * lat)
            if ex > 0.0:
                eff = share * max(ex - depth, 0.0) + (u * u / (2.0 * a_max) if u > 0.0 else 0.0)
                ahead = min(ahead, eff)
            elif ex < 0.0:
                eff = share * max(-ex - depth, 0.0) + (u * u / (2.0 * a_max) if u < 0.0 else 0.0)
                astern = min(astern, eff)
    return ahead, astern


def _govern(
    v: NDArray,
    w: NDArray,
    pose: NDArray,
    mem_pts: NDArray,
    mem_unc: NDArray,
    mem_valid: NDArray,
    cur_pts: NDArray,
    cur_unc: NDArray,
    cur_valid: NDArray,
    cur_credit: NDArray,
    prm: NDArray,
    out: NDArray,
    static_out: NDArray,
) -> None:
    """Governed speeds of M robots: remembered static echoes plus this step's robot echoes.

    Args:
        v, w: Commanded speeds, shape (M,) [m/s, rad/s].
        pose: Poses, shape (M, 3).
        mem_pts, mem_unc, mem_valid: Remembered echoes, world frame, (M, P, 2), (M, P).
        cur_pts, cur_unc, cur_valid: This step's echoes on moving robots, (M, Q, 2), (M, Q).
        cur_credit: Their receding speed along each robot's heading, (M, Q) [m/s]
            (positive: moving the way the robot faces).
        prm: ``[radius, a_max, dt, gain, gap, share, static_share]``.
        out: Written with the governed v, shape (M,).
        static_out: Written with v governed by the static echoes alone, shape (M,).
    """
    radius, a_max, dt, gain, gap, share, static_share = (
        prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6],
    )  # fmt: skip
    reach = radius + gap
    for m in nb.prange(v.shape[0]):
        vm = v[m]
        turn = max(min(w[m] * (abs(vm) / a_max + dt), math.pi / 2), -math.pi / 2)
        x, y, th = pose[m, 0], pose[m, 1], pose[m, 2]
        # a travel that bounds the speed above |v| leaves v as it is: echoes surely
        # farther than that (with a margin for rounding) need not be scanned
        av = abs(vm)
        beyond = max(av * av / (2.0 * a_max) + av * dt, av / gain) + 1e-6 if gain > 0.0 else np.inf
        ahead, astern = _scan(x, y, th, mem_pts[m], mem_unc[m], mem_valid[m], mem_unc[m],
                              False, reach, turn, static_share, a_max, np.inf, np.inf,
                              beyond)  # fmt: skip
        hi = _stop_bound(ahead, a_max, dt, gain)
        lo = _stop_bound(astern, a_max, dt, gain)
        static_out[m] = min(max(vm, -lo), hi)
        ahead, astern = _scan(x, y, th, cur_pts[m], cur_unc[m], cur_valid[m], cur_credit[m],
                              True, reach, turn, share, a_max, ahead, astern, beyond)  # fmt: skip
        hi = _stop_bound(ahead, a_max, dt, gain)
        lo = _stop_bound(astern, a_max, dt, gain)
        out[m] = min(max(vm, -lo), hi)


_govern_serial, _govern_parallel = serial_and_parallel(_govern)


def _run_governor(
    v: ArrayLike, omega: ArrayLike, shape: tuple[int, ...], pose: ArrayLike,
    mem: tuple[NDArray, NDArray, NDArray], cur: tuple[NDArray, ...] | None,
    prm: tuple[float, ...],
) -> tuple[NDArray, NDArray]:  # fmt: skip
    """:func:`_govern` of the M robots of ``shape``: ``(governed v, v by mem alone)`` (M,).

    ``mem``: the static echoes (M, P, ...); ``cur``: the moving ones (M, Q, ...), or
    None; ``prm``: ``[radius, a_max, dt, gain, gap, share, static_share]``.
    """
    M = int(np.prod(shape))
    if cur is None:
        cur = (np.zeros((M, 0, 2)), np.zeros((M, 0)), np.zeros((M, 0), bool), np.zeros((M, 0)))
    out, static = np.empty(M), np.empty(M)
    kernel = _govern_parallel if M >= CONTROLLER_PARALLEL_MIN else _govern_serial
    kernel(
        np.ascontiguousarray(np.broadcast_to(v, shape), float).reshape(M),
        np.ascontiguousarray(np.broadcast_to(omega, shape), float).reshape(M),
        np.ascontiguousarray(pose, float).reshape(M, 3),
        *mem, *cur, np.array(prm, float), out, static,
    )  # fmt: skip
    return out, static


def check_memory_steps(steps: object, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``steps`` (an echo memory's length in
    control steps) is an int >= 1."""
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"{name} must be an int >= 1, got {steps!r}")


class EchoMemory:
    """The static echoes of the last ``steps`` control steps of many robots, world frame.

    A ring buffer: each :meth:`update` overwrites the oldest step.

    Args:
        shape: Leading shape of the robots, e.g. (B, N).
        steps: Steps remembered (1: the current readings only).
        max_range, min_range: Sonar range limits [m].
    """

    def __init__(
        self, shape: tuple[int, ...], steps: int, max_range: float, min_range: float
    ) -> None:
        check_memory_steps(steps, "EchoMemory.steps")
        self.max_range, self.min_range = max_range, min_range
        self.shape = tuple(shape)
        self.points = np.zeros((*shape, steps, 16, 2))
        self.uncertainty = np.zeros((*shape, steps, 16))
        self.valid = np.zeros((*shape, steps, 16), dtype=bool)
        self.static_bound = np.zeros(shape)
        self._slot = 0

    def reset(self, index: int | tuple[int, ...] | NDArray | None = None) -> None:
        """Forget every robot's echoes, or those of ``index`` (into the leading axes, or
        a boolean mask of the leading shape)."""
        if index is None:
            self.valid[...] = False
        else:
            self.valid[index] = False

    def update(self, pose: ArrayLike, ranges: ArrayLike, moving: ArrayLike | None = None) -> None:
        """Store the current readings: poses (*shape, 3), ranges (*shape, 16).

        The echoes of :func:`echoes`, moved to the world frame (one compiled pass).

        Args:
            moving: Echoes on moving robots, (*shape, 16) bool: not remembered.
        """
        M = int(np.prod(self.shape))
        p = np.ascontiguousarray(pose, float).reshape(M, 3)
        T = self.valid.shape[-2]
        _store(
            p, np.cos(p[:, 2]), np.sin(p[:, 2]),
            np.ascontiguousarray(ranges, float).reshape(M, 16),
            np.zeros((M, 16), bool) if moving is None
            else np.ascontiguousarray(moving, bool).reshape(M, 16),
            self.min_range + 1e-6, self.max_range - 1e-6, self._slot,
            self.points.reshape(M, T, 16, 2), self.uncertainty.reshape(M, T, 16),
            self.valid.reshape(M, T, 16),
        )  # fmt: skip
        self._slot = (self._slot + 1) % T

    def local(self, pose: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Every remembered echo in the frame of ``pose``: points (*shape, P, 2), P = steps·16."""
        p = np.asarray(pose, float)
        d = self.points.reshape(*self.shape, -1, 2) - p[..., None, :2]
        c, s = np.cos(p[..., 2:3]), np.sin(p[..., 2:3])
        pts = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
        return pts, self.uncertainty.reshape(*self.shape, -1), self.valid.reshape(*self.shape, -1)

    def govern(
        self,
        v: ArrayLike,
        omega: ArrayLike,
        pose: ArrayLike,
        governor: Governor,
        *,
        static_share: float | None = None,
        moving: tuple[NDArray, NDArray, NDArray, NDArray] | None = None,
    ) -> NDArray:
        """Governed speeds of every robot (one compiled call).

        Args:
            v, omega: Commands, shape ``shape`` [m/s, rad/s].
            pose: Current poses, shape (*shape, 3).
            governor: The governor's settings.
            static_share: The share of the remembered echoes (default ``share``): 1
                when every robot around is known (its echoes are ``moving`` ones, never
                remembered), so that what is remembered cannot come the other way.
            moving: This step's echoes on moving robots ``(points (*shape, Q, 2) world
                frame, uncertainty (*shape, Q), valid (*shape, Q), receding speed along
                the heading (*shape, Q))``, or None.

        Returns:
            The governed v, shape ``shape`` [m/s]. :attr:`static_bound` then holds the
            command governed by the remembered static echoes alone (what the walls and
            furniture allow).
        """
        M = int(np.prod(self.shape))
        cur = None
        if moving is not None:
            q = moving[1].shape[-1]
            cur = (
                np.ascontiguousarray(moving[0], float).reshape(M, q, 2),
                np.ascontiguousarray(moving[1], float).reshape(M, q),
                np.ascontiguousarray(moving[2], bool).reshape(M, q),
                np.ascontiguousarray(moving[3], float).reshape(M, q),
            )
        mem = (self.points.reshape(M, -1, 2), self.uncertainty.reshape(M, -1),
               self.valid.reshape(M, -1))  # fmt: skip
        out, static = _run_governor(
            v, omega, self.shape, pose, mem, cur, governor.params(static_share)
        )
        self.static_bound = static.reshape(self.shape)
        return out.reshape(self.shape)


def free_travel(
    points: ArrayLike,
    uncertainty: ArrayLike,
    valid: ArrayLike,
    radius: float,
    gap: float = 0.05,
    turn: ArrayLike = 0.0,
    headings: int = _HEADINGS,
) -> tuple[NDArray, NDArray]:
    """Straight-line travel before the body touches an echo, ahead and astern.

    Args:
        points: Echoes in the robot frame, shape (..., P, 2) [m].
        uncertainty: Their lateral uncertainty, shape (..., P) [m].
        valid: Which are echoes, shape (..., P).
        radius: Robot body radius R [m].
        gap: Extra clearance kept around the body [m].
        turn: Heading change δ expected while braking, broadcastable to (...) [rad]:
            the travel is the least over ``headings`` directions from 0 to δ.
        headings: Directions sampled between 0 and δ (≥ 1).

    Returns:
        ``(ahead, astern)``, shape (...) each [m], ``inf`` with no echo in the way.
    """
    p = np.asarray(points, float)
    hx, hy = p[..., None, :, 0], p[..., None, :, 1]  # (..., 1, P)
    frac = np.linspace(0.0, 1.0, headings) if headings > 1 else np.zeros(1)
    delta = np.asarray(turn, float)[..., None] * frac  # (..., H)
    c, s = np.cos(delta)[..., None], np.sin(delta)[..., None]
    x = c * hx + s * hy  # echoes in the frame turned by δ
    y = -s * hx + c * hy
    lateral = np.maximum(np.abs(y) - np.asarray(uncertainty, float)[..., None, :], 0.0)
    reach = radius + gap
    inside = np.asarray(valid, bool)[..., None, :] & (lateral < reach)
    depth = np.sqrt(np.maximum(reach**2 - lateral**2, 0.0))
    ahead = np.where(inside & (x > 0.0), x - depth, np.inf).min(axis=(-1, -2))
    astern = np.where(inside & (x < 0.0), -x - depth, np.inf).min(axis=(-1, -2))
    return np.maximum(ahead, 0.0), np.maximum(astern, 0.0)


def govern_speed(
    v: ArrayLike,
    omega: ArrayLike,
    echoes_local: tuple[NDArray, NDArray, NDArray],
    governor: Governor,
) -> NDArray:
    """Clip the linear speed so that the robot can stop before any (static) echo.

    The same compiled law as :meth:`EchoMemory.govern`, for echoes already in the
    robot frame (from :func:`echoes` or :meth:`EchoMemory.local`).

    Args:
        v: Commanded linear speeds, shape (...) [m/s].
        omega: Commanded turn rates, shape (...) [rad/s].
        echoes_local: ``(points (..., P, 2), uncertainty (..., P), valid (..., P))`` in
            the robot frame.
        governor: The governor's settings.

    Returns:
        The governed speeds, shape (...) [m/s].
    """
    pts, unc, valid = (np.asarray(a) for a in echoes_local)
    shape = np.broadcast_shapes(np.shape(v), np.shape(omega), pts.shape[:-2])
    P = pts.shape[-2]
    M = int(np.prod(shape))
    mem = (
        np.ascontiguousarray(np.broadcast_to(pts, (*shape, P, 2)), float).reshape(M, P, 2),
        np.ascontiguousarray(np.broadcast_to(unc, (*shape, P)), float).reshape(M, P),
        np.ascontiguousarray(np.broadcast_to(valid, (*shape, P)), bool).reshape(M, P),
    )
    out, _ = _run_governor(v, omega, shape, np.zeros((M, 3)), mem, None, governor.params())
    return out.reshape(shape) if shape else out[0]
