"""Hybrids of static and dynamic feedback linearization (thesis Ch. 4 intro, Sec. 6.3).

:class:`ThesisHybrid` is the thesis's switch: static FL (controller 3) while the
follower's speed is below ``v_threshold``, dynamic FL (controller 4) otherwise. The
thesis names its weaknesses (Sec. 6.3): no constant threshold suits every
acceleration, and the command jumps at the switch — the two laws even converge
different points (controller 3 the offset point, controller 4 the origin), so a switch
moves the target by o.

:class:`BlendedHybrid` is this project's replacement. Three changes:

1. *One target.* Its static part uses ``origin_on_slot`` (:mod:`controllers.static_fl`),
   so both laws put the origin on the slot and agree in steady motion.
2. *A blend, not a switch.* ``u = (1 − w) u_static + w u_dynamic`` with a C¹
   smoothstep weight ``w(s)``, so the command is continuous in the state.
3. *An acceleration-aware, look-ahead speed.* ``s = min(|ξ|, |ξ + a_s τ|)`` with the
   dynamic law's own acceleration a_s over a horizon τ: a follower braking toward
   ξ = 0 hands over to the static law *before* the singularity, not after. The blend
   band ``[s_lo, s_lo + a_max τ_band]`` is set by how fast the robot can change speed
   rather than by a hand-picked speed.

Both keep the dynamic extension ξ synchronized with the commanded speed, so a hand-over
to the dynamic law starts from the speed the robot actually has.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from controllers.dynamic_fl import (
    DynamicFLGains,
    dynamic_fl_accel,
    forget_extension,
    reset_singular,
    start_extension,
)
from controllers.state import PairState
from controllers.static_fl import StaticFLGains, static_fl_command
from formation_env.kinematics import scale_velocity

__all__ = ["BlendedHybrid", "BlendedHybridGains", "ThesisHybrid", "ThesisHybridGains"]


@dataclass(frozen=True, kw_only=True)
class ThesisHybridGains:
    """Gains of the thesis's hybrid.

    Attributes:
        static: Controller 3's gains.
        dynamic: Controller 4's gains.
        v_threshold: Switching speed [m/s] (the thesis: "an arbitrary small value").
    """

    static: StaticFLGains = field(default_factory=StaticFLGains)
    dynamic: DynamicFLGains = field(default_factory=DynamicFLGains)
    v_threshold: float = 0.05  # [m/s]

    def __post_init__(self) -> None:
        if not self.v_threshold > self.dynamic.v_lower:
            raise ValueError(
                "ThesisHybridGains.v_threshold must be > dynamic.v_lower [m/s], "
                f"got {self.v_threshold!r}"
            )


@dataclass(frozen=True, kw_only=True)
class BlendedHybridGains:
    """Gains of the blended hybrid.

    Attributes:
        static: Static part's gains (``origin_on_slot`` defaults to True here).
        dynamic: Dynamic part's gains.
        horizon: Look-ahead τ of the speed that drives the blend [s].
        band_time: Width of the blend band in time at a_max, τ_band [s].
        s_lo: Speed below which the static law acts alone [m/s]; at least 2 v_lower.
    """

    static: StaticFLGains = field(default_factory=lambda: StaticFLGains(origin_on_slot=True))
    dynamic: DynamicFLGains = field(default_factory=DynamicFLGains)
    horizon: float = 0.5  # [s]
    band_time: float = 0.3  # [s]
    s_lo: float = 0.02  # [m/s]

    def __post_init__(self) -> None:
        if not self.horizon >= 0.0:
            raise ValueError(f"BlendedHybridGains.horizon must be >= 0 [s], got {self.horizon!r}")
        if not self.band_time > 0.0:
            raise ValueError(
                f"BlendedHybridGains.band_time must be > 0 [s], got {self.band_time!r}"
            )
        if not self.s_lo >= self.dynamic.v_lower:
            raise ValueError(
                f"BlendedHybridGains.s_lo must be >= dynamic.v_lower [m/s], got {self.s_lo!r}"
            )


def _smoothstep(x: NDArray) -> NDArray:
    """C¹ ramp 3x² − 2x³ on [0, 1], clamped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _check_dt(dt: float) -> None:
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 [s], got {dt!r}")


class _Branches(NamedTuple):
    """One step's two candidate commands, and ξ and a_s they came from, shape (...) each.

    Attributes:
        xi: ξ at the start of the step [m/s].
        a_s: Controller 4's acceleration, clipped to ±a_max [m/s²].
        v_static, w_static: Controller 3's command, scaled into the limits [m/s, rad/s].
        v_dynamic, w_dynamic: Controller 4's: ξ after the step, ω clipped [m/s, rad/s].
    """

    xi: NDArray
    a_s: NDArray
    v_static: NDArray
    w_static: NDArray
    v_dynamic: NDArray
    w_dynamic: NDArray


HybridGainsT = TypeVar("HybridGainsT", "ThesisHybridGains", "BlendedHybridGains")


class _Hybrid(Generic[HybridGainsT], abc.ABC):
    """What both hybrids share: ξ, ``reset``, and the two branches they choose between.

    Each step computes controller 4's command (a_s clipped to ±a_max, ξ integrated and
    clipped to ±v_max, ω clipped: clip, never scale ξ) and controller 3's (velocity
    scaled into the limits); :meth:`_mix` of the subclass combines them, and ξ is held
    at the commanded speed.
    """

    name: ClassVar[str]
    _default_gains: ClassVar[Callable[[], Any]]

    def __init__(self, gains: HybridGainsT | None = None) -> None:
        self.gains: HybridGainsT = type(self)._default_gains() if gains is None else gains
        self._xi: NDArray[np.float64] | None = None

    @property
    def xi(self) -> NDArray | None:
        """The dynamic extension ξ [m/s], shape (...), or None after a reset."""
        return self._xi

    def reset(self, mask: NDArray[np.bool_] | None = None) -> None:
        """Forget ξ, everywhere or where ``mask`` (batch shape) is True."""
        self._xi = forget_extension(self._xi, mask)

    def __call__(self, state: PairState, dt: float) -> tuple[NDArray, NDArray]:
        """Command ``(v, omega)`` [m/s, rad/s], shape (...) each, inside the limits.

        Raises:
            ValueError: If ``dt`` is not positive.
        """
        _check_dt(dt)
        dyn, lim = self.gains.dynamic, self.gains.dynamic.limits
        self._xi = start_extension(self._xi, state)
        xi = reset_singular(self._xi, self._xi, dyn.v_lower)
        a_s, w_dyn = dynamic_fl_accel(state, xi, dyn)
        a_s = np.clip(a_s, -lim.a_max, lim.a_max)
        xi_new = np.clip(xi + a_s * dt, -lim.v_max, lim.v_max)
        w_dyn = np.clip(w_dyn, -lim.w_max, lim.w_max)  # as controller 4: clip, never scale ξ
        v_st, w_st = scale_velocity(
            *static_fl_command(state, self.gains.static), lim.v_max, lim.w_max
        )
        v, omega = self._mix(state, _Branches(xi, a_s, v_st, w_st, xi_new, w_dyn))
        self._xi = reset_singular(v, xi, dyn.v_lower)
        return v, omega

    @abc.abstractmethod
    def _mix(self, state: PairState, b: _Branches) -> tuple[NDArray, NDArray]:
        """The command ``(v, omega)`` from the two branches."""


class ThesisHybrid(_Hybrid[ThesisHybridGains]):
    """The thesis's hybrid: a hard switch at ``|v_s| = v_threshold`` (Ch. 4 intro).

    Args:
        gains: Gains; thesis defaults when omitted.
    """

    name = "hybrid"
    _default_gains = ThesisHybridGains

    def _mix(self, state: PairState, b: _Branches) -> tuple[NDArray, NDArray]:
        use_static = np.abs(state.follower_vel[..., 0]) < self.gains.v_threshold  # Ch. 4
        v = np.where(use_static, b.v_static, b.v_dynamic)
        return v, np.where(use_static, b.w_static, b.w_dynamic)


class BlendedHybrid(_Hybrid[BlendedHybridGains]):
    """This project's hybrid: a look-ahead, acceleration-aware blend (module docstring).

    Args:
        gains: Gains; defaults when omitted.
    """

    name = "blended_hybrid"
    _default_gains = BlendedHybridGains

    def blend_weight(self, xi: NDArray, a_s: NDArray) -> NDArray:
        """Weight w ∈ [0, 1] of the dynamic law for speed ξ [m/s], acceleration a_s [m/s²]."""
        g = self.gains
        s = np.minimum(np.abs(xi), np.abs(xi + a_s * g.horizon))  # look-ahead speed
        s_hi = g.s_lo + g.dynamic.limits.a_max * g.band_time
        return _smoothstep((s - g.s_lo) / (s_hi - g.s_lo))

    def _mix(self, state: PairState, b: _Branches) -> tuple[NDArray, NDArray]:
        w = self.blend_weight(b.xi, b.a_s)
        v = (1.0 - w) * b.v_static + w * b.v_dynamic  # both inside the limits: so is the blend
        omega = (1.0 - w) * b.w_static + w * b.w_dynamic
        return v, omega
