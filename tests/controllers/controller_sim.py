"""A small closed-loop simulator for the controller tests (leader + followers, no env).

It uses the project's one kinematics (``unicycle_step``, ``scale_velocity``,
``limit_acceleration``) with noise off, the leader on a constant-velocity profile.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from controllers.state import pair_state
from formation_env.geometry import formation_errors, slot_position
from formation_env.kinematics import limit_acceleration, scale_velocity, unicycle_step
from formation_env.robot import P3AT, RobotConfig


@dataclass
class Trace:
    """Recorded closed loop: errors at the origin (T, N, 3), poses, commands."""

    errors: NDArray
    leader: NDArray
    followers: NDArray
    commands: NDArray
    applied: NDArray


def displaced_starts(
    leader_pose: NDArray, slots: NDArray, shift: float = 0.4, turn: float = 0.3
) -> NDArray:
    """Follower poses displaced from their slots by ``shift`` [m] and ``turn`` [rad]."""
    pos = slot_position(leader_pose, slots)
    n = len(slots)
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False) + 0.4
    x = pos[:, 0] + shift * np.cos(ang)
    y = pos[:, 1] + shift * np.sin(ang)
    th = leader_pose[2] + turn * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return np.stack([x, y, th], axis=-1)


def run(
    controller,
    follower_pose: NDArray,
    slots: NDArray,
    *,
    steps: int,
    v_l: float = 0.3,
    w_l: float = 0.05,
    follower_v: float = 0.3,
    dt: float = 0.1,
    limits: RobotConfig = P3AT,
    leader_pose: NDArray | None = None,
    profile: Callable[[float], tuple[float, float, float, float]] | None = None,
) -> Trace:
    """Run leader and followers for ``steps`` control steps.

    The leader drives constant ``(v_l, w_l)``, or ``profile(t) -> (v, w, a, alpha)``.
    """
    lim = limits
    lp = np.zeros(3) if leader_pose is None else np.asarray(leader_pose, dtype=float)
    fp = np.array(follower_pose, dtype=float)
    n = len(fp)
    v = np.full(n, follower_v)
    w = np.zeros(n)
    controller.reset()
    errs, lps, fps, cmds, apps = [], [], [], [], []
    for k in range(steps):
        if profile is None:
            vl, wl, al, alphal = v_l, w_l, 0.0, 0.0
        else:
            vl, wl, al, alphal = profile(k * dt)
        state = pair_state(
            np.broadcast_to(lp, (n, 3)),
            np.broadcast_to([vl, wl], (n, 2)),
            fp,
            slots,
            leader_acc=np.broadcast_to([al, alphal], (n, 2)),
            follower_vel=np.stack([v, w], -1),
        )
        v_c, w_c = controller(state, dt)
        v_c, w_c = scale_velocity(v_c, w_c, lim.v_max, lim.w_max)
        v, w = limit_acceleration(v, w, v_c, w_c, lim.a_max, lim.alpha_max, dt)
        cmds.append(np.stack([v_c, w_c], -1))
        apps.append(np.stack([v, w], -1))
        fp = unicycle_step(fp, v, w, dt)
        lp = unicycle_step(lp, vl, wl, dt)
        errs.append(formation_errors(np.broadcast_to(lp, (n, 3)), fp, slots))
        lps.append(lp)
        fps.append(fp)
    return Trace(
        errors=np.array(errs),
        leader=np.array(lps),
        followers=np.array(fps),
        commands=np.array(cmds),
        applied=np.array(apps),
    )


def rms(x: NDArray, axis: int = 0) -> NDArray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))
