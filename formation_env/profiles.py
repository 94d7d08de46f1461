"""Leader policies: the velocity profiles of thesis Sec. 3.3.3 (Fig. 3.13), a waypoint
route, and user callables.

Every leader policy is batched over worlds: called with the leader states
``(B, 5)`` = ``[x, y, θ, v, ω]`` [m, m, rad, m/s, rad/s] and the profile time ``t``
``(B,)`` [s] (counted from the end of the warm-up), it returns ``(v, ω)`` commands
broadcastable to ``(B,)``. The commands then pass through the robot's velocity scaling
and acceleration limits like any other.

| name | v(t) [m/s] | ω(t) [rad/s] |
|---|---|---|
| ``vc_wc`` | 0.3 | 0.05 |
| ``vd_wc`` | 0.3 + 0.1 sin(2πt/45) | 0.05 |
| ``vc_wd`` | 0.3 | 0.08 sin(2πt/60) |
| ``vd_wd`` | 0.3 + 0.1 sin(2πt/45) | 0.08 sin(2πt/60) + 0.03 sin(2πt/23) |
| ``mix`` | 60 s each of the four above, in that order, repeating | |
| ``random`` | seeded sum of three sines, 0.1 ≤ v ≤ 0.45 | \\|ω\\| ≤ 0.15 |
| ``table3_2`` | one of ``vc_wc``, ``vc_wd``, ``vd_wd`` (Table 3.2's), drawn by episode seed | |
| ``route`` | static-FL point control through the map's waypoints | |
| ``stop`` | 0 | 0 |
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PROFILES",
    "TABLE3_2_PROFILES",
    "LeaderContext",
    "LeaderDriver",
    "callable_command",
    "profile_command",
]

#: Names accepted by ``FormationConfig.leader`` besides ``"agent"`` and callables.
PROFILES: tuple[str, ...] = (
    "vc_wc",
    "vd_wc",
    "vc_wd",
    "vd_wd",
    "mix",
    "random",
    "route",
    "stop",
    "table3_2",
)
#: The profiles ``table3_2`` draws from, one per episode (Table 3.2's profiles 1–3).
TABLE3_2_PROFILES: tuple[str, ...] = ("vc_wc", "vc_wd", "vd_wd")


@dataclass(frozen=True)
class LeaderContext:
    """What a leader plugin is built from: no simulator, only the scenario.

    Attributes:
        config: The scenario (map, robot, sonar, dt, slots).
        num_worlds: B.
        layout: Field name → slice of the leader's observation row.
    """

    config: Any
    num_worlds: int
    layout: dict[str, slice]


#: Constant warm-up command (the thesis's t_p phase) [m/s, rad/s].
WARMUP_COMMAND = (0.3, 0.05)
_TAU = 2.0 * np.pi
_MIX_ORDER = ("vc_wc", "vd_wc", "vc_wd", "vd_wd")
_MIX_PERIOD = 60.0  # [s] per profile in "mix"


def profile_command(name: str, t: NDArray) -> tuple[NDArray, NDArray]:
    """Evaluate a deterministic velocity profile.

    Args:
        name: ``vc_wc``, ``vd_wc``, ``vc_wd``, ``vd_wd``, ``mix`` or ``stop``.
        t: Profile time, shape (B,) [s].

    Returns:
        ``(v, omega)``, each shape (B,) [m/s, rad/s].
    """
    t = np.asarray(t, dtype=float)
    if name == "mix":
        seg = np.floor(t / _MIX_PERIOD).astype(np.int64) % len(_MIX_ORDER)
        local = np.mod(t, _MIX_PERIOD)
        v = np.empty_like(t)
        w = np.empty_like(t)
        for k, sub in enumerate(_MIX_ORDER):  # four profiles, not a loop over worlds
            m = seg == k
            v[m], w[m] = profile_command(sub, local[m])
        return v, w
    one = np.ones_like(t)
    if name == "vc_wc":
        return 0.3 * one, 0.05 * one
    if name == "vd_wc":
        return 0.3 + 0.1 * np.sin(_TAU * t / 45.0), 0.05 * one
    if name == "vc_wd":
        return 0.3 * one, 0.08 * np.sin(_TAU * t / 60.0)
    if name == "vd_wd":
        return (
            0.3 + 0.1 * np.sin(_TAU * t / 45.0),
            0.08 * np.sin(_TAU * t / 60.0) + 0.03 * np.sin(_TAU * t / 23.0),
        )
    if name == "stop":
        return 0.0 * one, 0.0 * one
    raise ValueError(f"profile must be one of {PROFILES}, got {name!r}")


def _policy_name(policy: Any) -> str:
    return getattr(policy, "__name__", type(policy).__name__)


def callable_command(policy: Any, out: Any, B: int) -> tuple[NDArray, NDArray]:
    """Read a leader callable's return as ``(v, ω)``, each shape (B,).

    Accepted: a pair ``(v, ω)`` (tuple or list), each a real scalar or broadcastable to
    (B,); an array of shape (B, 2) (one ``[v, ω]`` row per world) or (2,) (one command
    for all worlds). Anything else raises, naming the policy.

    Raises:
        TypeError: not a pair or an array, or a component is not real numbers.
        ValueError: a wrong shape, or a non-finite command.
    """
    name = _policy_name(policy)
    form = f"(v, omega), each a scalar or shape ({B},), or an array of shape ({B}, 2)"
    if isinstance(out, np.ma.MaskedArray):
        raise TypeError(f"leader policy {name!r} returned a masked array; return plain numbers")
    if isinstance(out, np.ndarray) and out.dtype.kind in "biuf":
        if out.shape == (B, 2):
            v, w = out[:, 0], out[:, 1]
        elif out.shape == (2,):
            v, w = out[0], out[1]
        else:
            raise ValueError(
                f"leader policy {name!r} must return {form}; got an array of shape {out.shape}"
            )
    elif isinstance(out, (tuple, list)) and len(out) == 2:
        v, w = out
    else:
        got = (
            f"{type(out).__name__} of length {len(out)}"
            if isinstance(out, (tuple, list))
            else (f"{type(out).__name__} {out!r}"[:80])
        )
        raise TypeError(f"leader policy {name!r} must return {form}; got {got}")
    cmd = []
    for label, x in (("v", v), ("omega", w)):
        arr = np.asarray(x)
        if arr.dtype.kind not in "biuf" or isinstance(x, np.ma.MaskedArray):
            raise TypeError(
                f"leader policy {name!r} returned {label} of type {type(x).__name__} "
                f"(dtype {arr.dtype}); it must be real numbers"
            )
        try:
            cmd.append(np.broadcast_to(arr.astype(float), (B,)))
        except ValueError:
            raise ValueError(
                f"leader policy {name!r} returned {label} of shape {arr.shape}, which does not "
                f"broadcast to the ({B},) worlds; it must return {form}"
            ) from None
    if not (np.all(np.isfinite(cmd[0])) and np.all(np.isfinite(cmd[1]))):
        raise ValueError(f"leader policy {name!r} returned a non-finite (v, omega) command")
    return cmd[0], cmd[1]


class LeaderDriver:
    """The scripted leader of every world of a batch.

    Holds the per-world state a policy needs (the random profile's coefficients, the
    route's current waypoint) and resets it per world.

    Args:
        policy: A profile name or a batched callable ``(state (B, 5), t (B,)) -> (v, ω)``.
        num_worlds: B.
        route: Waypoints of the ``route`` policy, shape (W, 2) [m].
        cruise: Cruise speed of the ``route`` policy [m/s].
        offset: Offset of the controlled point ahead of the robot for ``route`` [m].
        switch_radius: Distance at which ``route`` moves to the next waypoint [m].
    """

    def __init__(
        self,
        policy: str | Callable[..., Any],
        num_worlds: int,
        *,
        route: NDArray | None = None,
        cruise: float = 0.3,
        offset: float = 0.3,
        switch_radius: float = 0.5,
    ) -> None:
        self.policy = policy
        self.route = np.zeros((0, 2)) if route is None else np.asarray(route, dtype=float)
        if policy == "route" and len(self.route) == 0:
            raise ValueError(
                "FormationConfig.leader 'route' needs a map with a route; this map has none"
            )
        self.cruise, self.offset, self.switch_radius = cruise, offset, switch_radius
        self.waypoint = np.zeros(num_worlds, dtype=np.int64)
        # random profile: 3 sines each for v and ω: amplitude, period [s], phase
        self.coef = np.zeros((num_worlds, 2, 3, 3))
        # table3_2: index into TABLE3_2_PROFILES of each world's episode
        self.choice = np.zeros(num_worlds, dtype=np.int64)

    def reset(
        self, ids: NDArray, rngs: list[np.random.Generator], circles: NDArray | None = None
    ) -> None:
        """Reset the worlds ``ids`` (one generator each, from their episode seed).

        Args:
            circles: This episode's circles of those worlds (k, K, 3), for a policy
                that observes (it plans on its map).
        """
        self.waypoint[ids] = 0
        if self.policy == "random":
            for b, rng in zip(ids, rngs):  # at reset only, one draw per world
                amp = rng.dirichlet(np.ones(3), size=2) * np.array([[0.15], [0.15]])
                period = rng.uniform(20.0, 90.0, size=(2, 3))
                phase = rng.uniform(0.0, _TAU, size=(2, 3))
                self.coef[b] = np.stack([amp, period, phase], axis=-1)
        if self.policy == "table3_2":
            for b, rng in zip(ids, rngs):  # at reset only, one draw per world
                self.choice[b] = rng.integers(len(TABLE3_2_PROFILES))
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            if getattr(self.policy, "observes", False):
                reset(ids, circles)
            else:
                reset(ids)

    def __call__(self, state: NDArray, t: NDArray) -> tuple[NDArray, NDArray]:
        """Commands of every world's leader, each shape (B,)."""
        if callable(self.policy):
            return callable_command(self.policy, self.policy(state, t), len(t))
        if self.policy == "random":
            c = self.coef
            s = np.sum(c[..., 0] * np.sin(_TAU * t[:, None, None] / c[..., 1] + c[..., 2]), -1)
            # v: 0.275 ± 0.15 stays in [0.125, 0.425]; ω: |ω| ≤ 0.15
            return 0.275 + s[:, 0], s[:, 1]
        if self.policy == "route":
            return self._route(state)
        if self.policy == "table3_2":
            v, w = np.empty(len(t)), np.empty(len(t))
            for k, name in enumerate(TABLE3_2_PROFILES):  # three profiles, not worlds
                m = self.choice == k
                v[m], w[m] = profile_command(name, t[m])
            return v, w
        return profile_command(self.policy, t)

    def _route(self, state: NDArray) -> tuple[NDArray, NDArray]:
        """Static feedback linearization of the offset point toward the waypoint (Eq. 2.8-2.9)."""
        o = self.offset
        x, y, th = state[:, 0], state[:, 1], state[:, 2]
        last = len(self.route) - 1
        wp = self.route[self.waypoint]
        near = np.hypot(wp[:, 0] - x, wp[:, 1] - y) < self.switch_radius
        self.waypoint = np.where(near & (self.waypoint < last), self.waypoint + 1, self.waypoint)
        wp = self.route[self.waypoint]
        px, py = x + o * np.cos(th), y + o * np.sin(th)
        ux, uy = 0.5 * (wp[:, 0] - px), 0.5 * (wp[:, 1] - py)
        speed = np.hypot(ux, uy)
        k = np.minimum(1.0, self.cruise / np.maximum(speed, 1e-12))
        ux, uy = ux * k, uy * k
        v = ux * np.cos(th) + uy * np.sin(th)  # Eq. (2.9): [v, ω] = A(θ)⁻¹ u
        w = (-ux * np.sin(th) + uy * np.cos(th)) / o
        return v, w
