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
   keeps the echoes of the last few steps in the world frame, and the governor uses
   them all, re-expressed in the robot's current frame.
3. **Free travel.** Driving straight, the body touches an echo (x, y) after
   ``x − √((R + g)² − y'²)``, where ``y'`` is |y| shrunk by the echo's uncertainty and
   the echo is in the swept band ``y' < R + g``; ahead is the least over echoes with
   x > 0, astern over x < 0. While braking the robot keeps turning, by up to
   δ = ω (|v|/a_max + dt): the travel is the least over headings sampled from 0 to δ
   (a conservative stand-in for the arc).
4. **Bound.** Each robot claims only a ``share`` of the free travel f (½: a governed
   robot coming the other way claims the rest). From speed v the robot stops within
   ``v²/(2 a_max)`` after reacting one control period late, so ``v`` is bounded by the
   root of ``v²/(2 a_max) + v dt = share·f``, and by ``k share·f`` near contact so that
   the bound goes to zero smoothly.

ω is never limited: turning in place cannot bring a circular body into contact, so a
governed robot can always turn away. Everything is vectorized over leading axes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formation_env.robot import P3AT_SONARS

__all__ = ["EchoMemory", "echoes", "free_travel", "govern_speed"]

_CONE_HALF_WIDTH = np.radians(7.5)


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


class EchoMemory:
    """The echoes of the last ``steps`` control steps of many robots, in the world frame.

    Args:
        shape: Leading shape of the robots, e.g. (B, N).
        steps: Steps remembered (1: the current readings only).
        max_range, min_range: Sonar range limits [m].
    """

    def __init__(
        self, shape: tuple[int, ...], steps: int, max_range: float, min_range: float
    ) -> None:
        if not isinstance(steps, int) or steps < 1:
            raise ValueError(f"EchoMemory.steps must be an int >= 1, got {steps!r}")
        self.max_range, self.min_range = max_range, min_range
        self.points = np.zeros((*shape, steps, 16, 2))
        self.uncertainty = np.zeros((*shape, steps, 16))
        self.valid = np.zeros((*shape, steps, 16), dtype=bool)
        self._slot = 0

    def reset(self, index: int | tuple[int, ...] | None = None) -> None:
        """Forget every robot's echoes, or those of ``index`` (into the leading axes)."""
        if index is None:
            self.valid[...] = False
        else:
            self.valid[index] = False

    def update(self, pose: ArrayLike, ranges: ArrayLike) -> None:
        """Store the current readings, poses (*shape, 3), ranges (*shape, 16)."""
        p = np.asarray(pose, float)
        local, unc, valid = echoes(ranges, self.max_range, self.min_range)
        c, s = np.cos(p[..., 2:3]), np.sin(p[..., 2:3])
        world = np.stack(
            [
                p[..., 0:1] + c * local[..., 0] - s * local[..., 1],
                p[..., 1:2] + s * local[..., 0] + c * local[..., 1],
            ],
            -1,
        )
        k = self._slot
        self.points[..., k, :, :] = world
        self.uncertainty[..., k, :] = unc
        self.valid[..., k, :] = valid
        self._slot = (k + 1) % self.valid.shape[-2]

    def local(self, pose: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Every remembered echo in the frame of ``pose``: points (*shape, P, 2), P = steps·16."""
        p = np.asarray(pose, float)
        shape = self.valid.shape[:-2]
        d = self.points.reshape(*shape, -1, 2) - p[..., None, :2]
        c, s = np.cos(p[..., 2:3]), np.sin(p[..., 2:3])
        pts = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
        return pts, self.uncertainty.reshape(*shape, -1), self.valid.reshape(*shape, -1)


def free_travel(
    points: ArrayLike,
    uncertainty: ArrayLike,
    valid: ArrayLike,
    radius: float,
    gap: float = 0.05,
    turn: ArrayLike = 0.0,
    headings: int = 4,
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
    *,
    radius: float,
    a_max: float,
    dt: float,
    gain: float = 1.0,
    gap: float = 0.05,
    share: float = 0.5,
) -> NDArray:
    """Clip the linear speed so that the robot can stop before any echo.

    Args:
        v: Commanded linear speeds, shape (...) [m/s].
        omega: Commanded turn rates, shape (...) [rad/s].
        echoes_local: ``(points, uncertainty, valid)`` in the robot frame, from
            :func:`echoes` or :meth:`EchoMemory.local`.
        radius: Robot body radius [m].
        a_max: Braking deceleration [m/s²].
        dt: Control period: the reaction delay [s].
        gain: Bound ``|v| ≤ gain · free`` near contact [1/s].
        gap: Clearance kept around the body [m].
        share: Fraction of the free travel this robot may use: an echo may be another
            robot braking toward it, and two governed robots split the gap between
            them (reciprocal responsibility; 1 for a world of static obstacles).

    Returns:
        The governed speeds, shape (...) [m/s].
    """
    v = np.asarray(v, float)
    turn = np.clip(np.asarray(omega, float) * (np.abs(v) / a_max + dt), -np.pi / 2, np.pi / 2)
    ahead, astern = free_travel(*echoes_local, radius, gap, turn=turn)
    ahead, astern = share * ahead, share * astern

    def bound(free: NDArray) -> NDArray:
        # the largest v with v² / (2a) + v dt <= free: it still stops in time
        stop = -a_max * dt + np.sqrt((a_max * dt) ** 2 + 2.0 * a_max * free)
        return np.minimum(stop, gain * free)

    return np.clip(v, -bound(astern), bound(ahead))
