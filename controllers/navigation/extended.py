"""Three-robot extended formation models and controllers (thesis Sec. 5.3, Appendix B).

Robot 1 is the real leader, robot 2 an obstacle or a wall (a virtual robot), robot 3
the follower; ``γ_i3 = β_i3 + θ_i3`` with the pair geometry of Sec. 3.1 (pairs (i, 3)).

**Static FL** (output: robot 3's offset point ``p_3 + o (cos θ_3, sin θ_3)``):

* obstacle avoidance with formation (Eq. 5.5–5.6), ``z = [d13, d23]``,
  ``ż = G u3 + F1 u1 + F2 u2``, ``G = [[cos γ13, o sin γ13], [cos γ23, o sin γ23]]``,
  ``F1 u1 = [−cos β13 v1, 0]``, ``F2 u2 = [0, −cos β23 v2]``;
* wall following with formation (Eq. 5.7–5.8), ``z = [d13, d23, β23]``,
  ``u = [v3, ω3, v2]`` (ω2 = 0), ``G = [[cos γ13, o sin γ13, 0],
  [cos γ23, o sin γ23, −cos β23], [−sin γ23/d23, o cos γ23/d23, sin β23/d23]]``,
  ``F u1 = [−cos β13 v1, 0, 0]``.

**Dynamic FL** (output: robot 3's origin, ξ = v3, inputs ``a3, ω3`` and, for the wall,
``a2``), derived by differentiating ``ḋ_i3 = v3 cos γ_i3 − v_i cos β_i3`` and
``β̇_i3 = (−v3 sin γ_i3 + v_i sin β_i3)/d_i3 − ω_i`` with ``γ̇_i3 = β̇_i3 + ω_i − ω3``::

    d̈_i3 = cos γ a3 + ξ sin γ ω3 − cos β a_i − ξ sin γ ω_i + (v_i β̇ sin β − ξ β̇ sin γ)
    β̈_i3 = −sin γ/d a3 + ξ cos γ/d ω3 + sin β/d a_i − ξ cos γ/d ω_i
           + (v_i β̇ cos β − ξ β̇ cos γ)/d + (ξ sin γ − v_i sin β) ḋ/d² − ω̇_i

(Eq. 5.9 and 5.11 with their P and L terms restated; the thesis's printed forms are
garbled). These are checked against finite differences in the tests.

**Singularities.** ``det G`` of Eq. 5.5 is ``o sin(γ23 − γ13)`` and that of Eq. 5.7 is
``(o/d23) cos(γ13 − θ23)``: singular when the leader and the obstacle lie on one line
through the follower, or, along a wall, when the leader is abeam of the follower
perpendicular to the wall (the normal case of a line formation). The laws here are
solved with *task priority*: the obstacle / wall rows (d23, β23) are the primary task,
solved exactly by the pseudo-inverse; the leader-distance row d13 is met as well as
possible in the primary task's null space with a damped least-squares inverse. Where G
is regular this equals ``G⁻¹ rhs`` (Eq. 5.6, 5.8, 5.10, 5.12); where it is singular the
follower keeps its obstacle or wall distance and relaxes d13, which is what Sec. 5.3.1
asks ("keeping a desired relative bearing is relaxed").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from controllers.state import check_positive
from formation_env.geometry import formation_geometry
from formation_env.kinematics import wrap_angle

__all__ = [
    "ExtendedGains",
    "ThreeRobot",
    "obstacle_dynamic_command",
    "obstacle_dynamic_model",
    "obstacle_static_command",
    "obstacle_static_model",
    "prioritized_solve",
    "three_robot",
    "wall_dynamic_command",
    "wall_dynamic_model",
    "wall_static_command",
    "wall_static_model",
]


@dataclass(frozen=True, kw_only=True)
class ExtendedGains:
    """Gains of the extended controllers.

    Attributes:
        c: Static-FL gain on z^d − z (Eq. 5.6, 5.8) [1/s].
        k_d: Dynamic-FL damping on ż (Eq. 5.10, 5.12) [1/s].
        k_p: Dynamic-FL stiffness on z^d − z [1/s²].
        offset: Offset o of the static-FL output point [m].
        damping: Damped least-squares factor λ of the secondary (d13) task [-].
    """

    c: float = 0.9  # [1/s]
    k_d: float = 1.6  # [1/s]
    k_p: float = 0.9  # [1/s²]
    offset: float = 0.3  # [m]
    damping: float = 0.1  # [-]

    def __post_init__(self) -> None:
        check_positive(self, "c", "k_d", "k_p", "offset", "damping")


class ThreeRobot(NamedTuple):
    """Geometry of the pairs (1, 3) and (2, 3), each shape (...) [m, rad]."""

    d13: NDArray
    beta13: NDArray
    gamma13: NDArray
    d23: NDArray
    beta23: NDArray
    gamma23: NDArray


def three_robot(p1: ArrayLike, p2: ArrayLike, p3: ArrayLike) -> ThreeRobot:
    """Geometry of leader p1, virtual robot p2 and follower p3 (poses (..., 3))."""
    d13, b13, _, g13 = formation_geometry(p1, p3)
    d23, b23, _, g23 = formation_geometry(p2, p3)
    return ThreeRobot(d13, b13, g13, d23, b23, g23)


def _offset(p3: ArrayLike, o: float) -> NDArray:
    p = np.array(p3, dtype=float)
    p[..., 0] += o * np.cos(p[..., 2])  # Eq. (B.1), o_y = 0
    p[..., 1] += o * np.sin(p[..., 2])
    return p


def obstacle_static_model(
    p1: ArrayLike, u1: ArrayLike, p2: ArrayLike, u2: ArrayLike, p3: ArrayLike, o: float
) -> tuple[NDArray, NDArray, ThreeRobot]:
    """``ż = G u3 + drift`` of Eq. 5.5 for ``z = [d13, d23]`` at the offset point.

    Args:
        p1, p2, p3: Poses of leader, obstacle, follower, shape (..., 3) [m, m, rad].
        u1, u2: ``[v, ω]`` of leader and obstacle, shape (..., 2) [m/s, rad/s].
        o: Offset of the output point [m].

    Returns:
        ``(G (..., 2, 2), drift (..., 2), geometry)``.
    """
    g = three_robot(p1, p2, _offset(p3, o))
    u1, u2 = np.asarray(u1, float), np.asarray(u2, float)
    c13, s13, c23, s23 = np.cos(g.gamma13), np.sin(g.gamma13), np.cos(g.gamma23), np.sin(g.gamma23)
    G = np.stack([np.stack([c13, o * s13], -1), np.stack([c23, o * s23], -1)], -2)  # Eq. (5.5)
    drift = np.stack(  # F1 u1 + F2 u2, Eq. (5.5)
        np.broadcast_arrays(-np.cos(g.beta13) * u1[..., 0], -np.cos(g.beta23) * u2[..., 0]), -1
    )
    return G, drift, g


def wall_static_model(
    p1: ArrayLike, u1: ArrayLike, p2: ArrayLike, p3: ArrayLike, o: float
) -> tuple[NDArray, NDArray, ThreeRobot]:
    """``ż = G u + drift`` of Eq. 5.7, ``z = [d13, d23, β23]``, ``u = [v3, ω3, v2]``.

    Args:
        p1, p2, p3: Poses of leader, wall point (heading along the wall), follower,
            shape (..., 3).
        u1: Leader ``[v1, ω1]``, shape (..., 2).
        o: Offset of the output point [m].

    Returns:
        ``(G (..., 3, 3), drift (..., 3), geometry)``.
    """
    g = three_robot(p1, p2, _offset(p3, o))
    u1 = np.asarray(u1, float)
    c13, s13, c23, s23 = np.cos(g.gamma13), np.sin(g.gamma13), np.cos(g.gamma23), np.sin(g.gamma23)
    cb, sb, d = np.cos(g.beta23), np.sin(g.beta23), g.d23
    zero = np.zeros_like(d)
    G = np.stack(  # Eq. (5.7)
        [
            np.stack([c13, o * s13, zero], -1),
            np.stack([c23, o * s23, -cb], -1),
            np.stack([-s23 / d, o * c23 / d, sb / d], -1),
        ],
        -2,
    )
    f1 = -np.cos(g.beta13) * u1[..., 0]  # F3 u1, Eq. (5.7)
    drift = np.stack(np.broadcast_arrays(f1, zero, zero), -1)
    return G, drift, g


def _pair_second_order(
    d: NDArray,
    beta: NDArray,
    gamma: NDArray,
    xi: NDArray,
    v_i: NDArray,
    w_i: NDArray,
    alpha_i: NDArray,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Rows of (d̈, β̈) of one pair: G rows for (a3, ω3), coefficients of (a_i, ω_i), P, ż."""
    cg, sg, cb, sb = np.cos(gamma), np.sin(gamma), np.cos(beta), np.sin(beta)
    d_dot = xi * cg - v_i * cb  # Eq. (3.15)
    b_dot = (-xi * sg + v_i * sb) / d - w_i  # Eq. (3.15)
    g_d = np.stack([cg, xi * sg], -1)  # d̈ row of G3 / G4, Eq. (5.9)
    g_b = np.stack([-sg / d, xi * cg / d], -1)
    f_d = np.stack(np.broadcast_arrays(-cb, -xi * sg), -1)  # coefficients of (a_i, ω_i)
    f_b = np.stack(np.broadcast_arrays(sb / d, -xi * cg / d), -1)
    p_d = v_i * b_dot * sb - xi * b_dot * sg  # P, Eq. (5.9)
    p_b = (
        (v_i * b_dot * cb - xi * b_dot * cg) / d + (xi * sg - v_i * sb) * d_dot / d**2 - alpha_i
    )  # L, Eq. (5.11), derived
    return g_d, g_b, f_d, f_b, np.stack([p_d, p_b], -1), np.stack([d_dot, b_dot], -1)


def obstacle_dynamic_model(
    p1: ArrayLike,
    u1: ArrayLike,
    acc1: ArrayLike,
    p2: ArrayLike,
    u2: ArrayLike,
    acc2: ArrayLike,
    p3: ArrayLike,
    xi: ArrayLike,
) -> tuple[NDArray, NDArray, NDArray, ThreeRobot]:
    """``z̈ = G3 [a3, ω3] + drift`` and ż of Eq. 5.9 for ``z = [d13, d23]`` at the origin.

    Args:
        p1, p2, p3: Poses, shape (..., 3).
        u1, u2: ``[v, ω]`` of leader and obstacle, shape (..., 2).
        acc1, acc2: ``[a, ω̇]`` of leader and obstacle, shape (..., 2).
        xi: Follower speed ξ = v3, shape (...) [m/s].

    Returns:
        ``(G3 (..., 2, 2), drift (..., 2) = F4 u1 + F5 u2 + P, z_dot (..., 2), geometry)``.
    """
    g = three_robot(p1, p2, p3)
    u1, u2, a1, a2 = (np.asarray(a, float) for a in (u1, u2, acc1, acc2))
    xi = np.asarray(xi, float)
    r1 = _pair_second_order(g.d13, g.beta13, g.gamma13, xi, u1[..., 0], u1[..., 1], a1[..., 1])
    r2 = _pair_second_order(g.d23, g.beta23, g.gamma23, xi, u2[..., 0], u2[..., 1], a2[..., 1])
    G = np.stack([r1[0], r2[0]], -2)  # Eq. (5.9)
    ex1 = np.stack(np.broadcast_arrays(a1[..., 0], u1[..., 1]), -1)  # û1 = [a1, ω1]
    ex2 = np.stack(np.broadcast_arrays(a2[..., 0], u2[..., 1]), -1)
    drift = np.stack(  # F4 û1 + F5 û2 + P, Eq. (5.9)
        [np.sum(r1[2] * ex1, -1) + r1[4][..., 0], np.sum(r2[2] * ex2, -1) + r2[4][..., 0]], -1
    )
    z_dot = np.stack([r1[5][..., 0], r2[5][..., 0]], -1)
    return G, drift, z_dot, g


def wall_dynamic_model(
    p1: ArrayLike,
    u1: ArrayLike,
    acc1: ArrayLike,
    p2: ArrayLike,
    v2: ArrayLike,
    p3: ArrayLike,
    xi: ArrayLike,
) -> tuple[NDArray, NDArray, NDArray, ThreeRobot]:
    """``z̈ = G4 [a3, ω3, a2] + drift`` and ż of Eq. 5.11, ``z = [d13, d23, β23]``.

    The virtual robot on the wall has ω2 = ω̇2 = 0 and speed v2 along its heading.

    Args:
        p1, p2, p3: Poses, shape (..., 3).
        u1: Leader ``[v1, ω1]``, shape (..., 2); acc1 its ``[a1, ω̇1]``.
        v2: Virtual robot's slide speed, shape (...) [m/s].
        xi: Follower speed ξ = v3, shape (...) [m/s].

    Returns:
        ``(G4 (..., 3, 3), drift (..., 3) = F6 û1 + L, z_dot (..., 3), geometry)``.
    """
    g = three_robot(p1, p2, p3)
    u1, a1 = np.asarray(u1, float), np.asarray(acc1, float)
    xi, v2 = np.asarray(xi, float), np.asarray(v2, float)
    zero = np.zeros(np.broadcast_shapes(xi.shape, v2.shape, g.d23.shape))
    r1 = _pair_second_order(g.d13, g.beta13, g.gamma13, xi, u1[..., 0], u1[..., 1], a1[..., 1])
    r2 = _pair_second_order(g.d23, g.beta23, g.gamma23, xi, v2 + zero, zero, zero)
    row = lambda gr, a2c: np.concatenate([gr, a2c[..., None]], -1)  # noqa: E731
    G = np.stack(  # Eq. (5.11): columns a3, ω3, a2
        [row(r1[0], zero), row(r2[0], r2[2][..., 0]), row(r2[1], r2[3][..., 0])], -2
    )
    ex1 = np.stack(np.broadcast_arrays(a1[..., 0], u1[..., 1]), -1)
    drift = np.stack(  # F6 û1 + L, Eq. (5.11)
        [np.sum(r1[2] * ex1, -1) + r1[4][..., 0], r2[4][..., 0], r2[4][..., 1]], -1
    )
    z_dot = np.stack([r1[5][..., 0], r2[5][..., 0], r2[5][..., 1]], -1)
    return G, drift, z_dot, g


def prioritized_solve(G: NDArray, rhs: NDArray, n_secondary: int, damping: float) -> NDArray:
    """Solve ``G u = rhs`` with the last rows primary and the first ``n_secondary`` rows secondary.

    ``u = J2⁺ r2 + N (J1 N)^# (r1 − J1 J2⁺ r2)``, N = I − J2⁺ J2, with ``^#`` a damped
    least-squares inverse (factor ``damping``). Equals ``G⁻¹ rhs`` where G is regular
    and the damping is negligible against J1 N.

    Args:
        G: Shape (..., m, n).
        rhs: Shape (..., m).
        n_secondary: Number of leading secondary rows.
        damping: λ of the damped inverse [-].

    Returns:
        u, shape (..., n).
    """
    J1, J2 = G[..., :n_secondary, :], G[..., n_secondary:, :]
    r1, r2 = rhs[..., :n_secondary], rhs[..., n_secondary:]
    J2p = np.linalg.pinv(J2)
    u0 = np.einsum("...ij,...j->...i", J2p, r2)
    n = G.shape[-1]
    N = np.eye(n) - J2p @ J2
    JN = J1 @ N
    A = JN @ np.swapaxes(JN, -1, -2)
    lam2 = damping**2 * np.clip(1.0 - np.linalg.det(A)[..., None, None] / damping**2, 0.0, 1.0)
    A = A + lam2 * np.eye(n_secondary)
    res = r1 - np.einsum("...ij,...j->...i", J1, u0)
    y = np.linalg.solve(A, res[..., None])[..., 0]
    return u0 + np.einsum("...ji,...j->...i", JN, y)


def _errors(z_d: NDArray, z: NDArray, angle_rows: tuple[int, ...]) -> NDArray:
    e = z_d - z
    for r in angle_rows:
        e[..., r] = wrap_angle(e[..., r])
    return e


def _solve(
    G: NDArray, drift: NDArray, z_dot: NDArray | None, z: NDArray, z_d: ArrayLike,
    angle_rows: tuple[int, ...], gains: ExtendedGains,
) -> NDArray:  # fmt: skip
    """The command ``u = G⁻¹ (law − drift)``, d13 the secondary task (prioritized).

    The law is ``c (z^d − z)`` for the static forms (``z_dot`` None, Eq. 5.6, 5.8) and
    ``−k_d ż + k_p (z^d − z)`` for the dynamic ones (Eq. 5.10, 5.12); ``angle_rows``
    of the error are wrapped.
    """
    e = _errors(np.asarray(z_d, float) + 0 * z, z, angle_rows)
    if z_dot is None:
        rhs = gains.c * e - drift  # Eq. (5.6), (5.8)
    else:
        rhs = -gains.k_d * z_dot + gains.k_p * e - drift  # Eq. (5.10), (5.12)
    return prioritized_solve(G, rhs, 1, gains.damping)


def obstacle_static_command(
    p1: ArrayLike,
    u1: ArrayLike,
    p2: ArrayLike,
    u2: ArrayLike,
    p3: ArrayLike,
    z_d: ArrayLike,
    gains: ExtendedGains,
) -> tuple[NDArray, NDArray]:
    """Obstacle avoidance with formation, static FL (Eq. 5.6): ``(v3, ω3)``.

    Args:
        z_d: Desired ``[d13^d, d23^d]``, shape (..., 2) [m].
        (others as :func:`obstacle_static_model`.)
    """
    G, drift, g = obstacle_static_model(p1, u1, p2, u2, p3, gains.offset)
    u = _solve(G, drift, None, np.stack([g.d13, g.d23], -1), z_d, (), gains)  # Eq. (5.6)
    return u[..., 0], u[..., 1]


def wall_static_command(
    p1: ArrayLike,
    u1: ArrayLike,
    p2: ArrayLike,
    p3: ArrayLike,
    z_d: ArrayLike,
    gains: ExtendedGains,
) -> tuple[NDArray, NDArray, NDArray]:
    """Wall following with formation, static FL (Eq. 5.8): ``(v3, ω3, v2)``.

    Args:
        z_d: Desired ``[d13^d, d23^d, β23^d]``, shape (..., 3) [m, m, rad].
        (others as :func:`wall_static_model`.)
    """
    G, drift, g = wall_static_model(p1, u1, p2, p3, gains.offset)
    z = np.stack([g.d13, g.d23, g.beta23], -1)
    u = _solve(G, drift, None, z, z_d, (2,), gains)  # Eq. (5.8)
    return u[..., 0], u[..., 1], u[..., 2]


def obstacle_dynamic_command(
    p1: ArrayLike,
    u1: ArrayLike,
    acc1: ArrayLike,
    p2: ArrayLike,
    u2: ArrayLike,
    acc2: ArrayLike,
    p3: ArrayLike,
    xi: ArrayLike,
    z_d: ArrayLike,
    gains: ExtendedGains,
) -> tuple[NDArray, NDArray]:
    """Obstacle avoidance with formation, dynamic FL (Eq. 5.10): ``(a3, ω3)``.

    ``û3 = G3⁻¹ (−k_d ż + k_p (z^d − z) − F4 û1 − F5 û2 − P)``; needs |ξ| > 0.
    """
    G, drift, z_dot, g = obstacle_dynamic_model(p1, u1, acc1, p2, u2, acc2, p3, xi)
    u = _solve(G, drift, z_dot, np.stack([g.d13, g.d23], -1), z_d, (), gains)  # Eq. (5.10)
    return u[..., 0], u[..., 1]


def wall_dynamic_command(
    p1: ArrayLike,
    u1: ArrayLike,
    acc1: ArrayLike,
    p2: ArrayLike,
    v2: ArrayLike,
    p3: ArrayLike,
    xi: ArrayLike,
    z_d: ArrayLike,
    gains: ExtendedGains,
) -> tuple[NDArray, NDArray, NDArray]:
    """Wall following with formation, dynamic FL (Eq. 5.12): ``(a3, ω3, a2)``.

    ``û = G4⁻¹ (−k_d ż + k_p (z^d − z) − F6 û1 − L)``; needs |ξ| > 0.
    """
    G, drift, z_dot, g = wall_dynamic_model(p1, u1, acc1, p2, v2, p3, xi)
    z = np.stack([g.d13, g.d23, g.beta23], -1)
    u = _solve(G, drift, z_dot, z, z_d, (2,), gains)  # Eq. (5.12)
    return u[..., 0], u[..., 1], u[..., 2]
