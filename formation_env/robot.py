"""The robot: the Pioneer 3-AT's limits, body radius and sonar ring, in one place.

Every hardware constant of the env lives here (thesis Sec. 3.1.1, "Target robot:
P3AT"): the velocity and acceleration saturations that bound every command, the
collision radius, and the mount poses of the 8 front and 8 rear sonars that sense
obstacles from 0.15 m to 7 m. The simulator, the controllers (which bound their
commands by a :class:`RobotConfig`) and the navigation layer (which reads
:data:`P3AT_SONARS`) all take them from here.

>>> from formation_env.robot import P3AT, P3AT_SONARS
>>> P3AT.v_max, P3AT.w_max  # [m/s], [rad/s]
(0.6, 0.75)
>>> P3AT_SONARS.shape  # x, y [m], heading [rad] of each sonar in the robot frame
(16, 3)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation_env.checks import positive

__all__ = ["P3AT", "P3AT_SONARS", "P3AT_SONARS_MM_DEG", "RobotConfig"]


@dataclass(frozen=True, kw_only=True)
class RobotConfig:
    """A unicycle robot's saturations and body (the P3AT's by default, Sec. 3.1.1).

    Commands are scaled to keep their curvature inside ``v_max``/``w_max`` and
    rate-limited by ``a_max``/``alpha_max`` (the control constraints of Sec. 3.1.1);
    ``radius`` is the disc the collision model and the sonars of other robots see.
    """

    v_max: float = 0.6  # [m/s]
    w_max: float = 0.75  # [rad/s]
    a_max: float = 0.3  # [m/s²]
    alpha_max: float = 0.8  # [rad/s²]
    radius: float = 0.30  # collision radius [m]

    def __post_init__(self) -> None:
        positive(self, "v_max", "w_max", "a_max", "alpha_max", "radius")


#: The Pioneer 3-AT.
P3AT = RobotConfig()

#: P3AT sonar ring: x, y [mm] and heading [deg] in the robot frame (8 front, 8 rear).
P3AT_SONARS_MM_DEG = np.array(
    [
        [147, 136, 90],
        [193, 119, 50],
        [227, 79, 30],
        [245, 27, 10],
        [245, -27, -10],
        [227, -79, -30],
        [193, -119, -50],
        [147, -136, -90],
        [-144, -136, -90],
        [-189, -119, -130],
        [-223, -79, -150],
        [-241, -27, -170],
        [-241, 27, 170],
        [-223, 79, 150],
        [-189, 119, 130],
        [-144, 136, 90],
    ],
    dtype=float,
)
#: The same in SI units: x, y [m], heading [rad], shape (16, 3).
P3AT_SONARS = np.column_stack(
    [P3AT_SONARS_MM_DEG[:, :2] / 1000.0, np.radians(P3AT_SONARS_MM_DEG[:, 2])]
)
