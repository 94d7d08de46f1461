"""Formation shapes as desired slots ``(d^d, β^d, θ^d)`` relative to a follower's leader.

``table3_1`` is the thesis's five-follower formation (Table 3.1). The other shapes
(Sec. 5.5) are laid out in the leader frame with a spacing ``s`` [m] and converted to
``(d, β)`` with β measured as in thesis Sec. 3.2.1, Fig. 3.2 (β = π is straight behind,
+π/2 on the left):

- ``line``: abreast, alternating left/right, at ``s, s, 2s, 2s, …``.
- ``column``: straight behind at ``s, 2s, 3s, …``.
- ``wedge``: a V opening backwards, alternating sides on the ±45° diagonals.
- ``diamond``: repeated (left-behind, right-behind, behind) units, 2s deep each.
- ``triangle``: filled rows behind the leader, row r holding r + 1 robots.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["SHAPES", "TABLE3_1", "formation_slots"]

_SQ8 = math.sqrt(8.0)
#: Table 3.1: (d^d [m], β^d [rad], θ^d [rad]) of the thesis's five followers.
TABLE3_1 = np.array(
    [
        [1.0, math.pi / 2, 0.0],
        [1.0, -math.pi / 2, 0.0],
        [_SQ8, 3 * math.pi / 4, 0.0],
        [_SQ8, -3 * math.pi / 4, 0.0],
        [3.0, math.pi, 0.0],
    ]
)


def _line(n: int) -> list[tuple[float, float]]:
    return [(0.0, (1 if i % 2 == 0 else -1) * (i // 2 + 1)) for i in range(n)]


def _column(n: int) -> list[tuple[float, float]]:
    return [(-(i + 1.0), 0.0) for i in range(n)]


def _wedge(n: int) -> list[tuple[float, float]]:
    return [(-(i // 2 + 1.0), (1 if i % 2 == 0 else -1) * (i // 2 + 1.0)) for i in range(n)]


def _diamond(n: int) -> list[tuple[float, float]]:
    unit = [(-1.0, 1.0), (-1.0, -1.0), (-2.0, 0.0)]
    return [(ox - 2.0 * (i // 3), oy) for i, (ox, oy) in ((i, unit[i % 3]) for i in range(n))]


def _triangle(n: int) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    row = 1
    while len(out) < n:
        out.extend((-float(row), -row / 2.0 + j) for j in range(row + 1))
        row += 1
    return out[:n]


_OFFSETS = {
    "line": _line,
    "column": _column,
    "wedge": _wedge,
    "diamond": _diamond,
    "triangle": _triangle,
}
#: Every named formation.
SHAPES: tuple[str, ...] = ("table3_1", *_OFFSETS)


def formation_slots(shape: str, n: int, spacing: float = 1.0) -> NDArray[np.float64]:
    """Desired slots of ``n`` followers in a named formation.

    Args:
        shape: One of :data:`SHAPES`.
        n: Number of followers (``table3_1`` holds at most 5).
        spacing: Grid spacing ``s`` of the generated shapes [m] (``table3_1`` ignores it).

    Returns:
        Slots ``(d^d, β^d, θ^d)``, shape (n, 3) [m, rad, rad].

    Raises:
        ValueError: unknown shape, or more than 5 followers in ``table3_1``.
    """
    if shape == "table3_1":
        if n > len(TABLE3_1):
            raise ValueError(
                f"FormationConfig.n_followers must be <= 5 for formation 'table3_1', got {n}"
            )
        return TABLE3_1[:n].copy()
    if shape not in _OFFSETS:
        raise ValueError(
            f"FormationConfig.formation must be one of {SHAPES} or a list of (d, beta) slots, "
            f"got {shape!r}"
        )
    off = np.array(_OFFSETS[shape](n), dtype=float).reshape(n, 2) * spacing
    d = np.hypot(off[:, 0], off[:, 1])
    beta = np.arctan2(off[:, 1], off[:, 0])
    return np.stack([d, beta, np.zeros(n)], axis=-1)
