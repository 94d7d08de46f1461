"""PNG plots of the Table 3.2 runs (:mod:`baselines.controllers`), matplotlib Agg backend.

Each plot shows the first seed of each profile (world ``p·S``):

* ``errors_<controller>.png``: e_d, e_β, e_θ of every follower over time, one column per
  profile (the thesis's Figs. 3.4, 3.6, 3.9, 3.11); the warm-up is shaded.
* ``velocities_<profile>.png``: v and ω of every follower and the leader, one column
  per controller (Figs. 3.15–3.17), profile phase only.
* ``trajectories_<profile>.png``: paths of the leader and followers with the formation
  drawn every 20 s, one panel per controller (Fig. 3.14).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from baselines.report import pyplot

if TYPE_CHECKING:
    from baselines.experiment import Results

__all__ = ["plot_all"]

_SNAPSHOT = 20.0  # [s] between formation snapshots on the trajectory plots
#: Figure margins of each kind of plot: left, right, bottom, top, wspace, hspace.
_MARGINS = {
    "errors": (0.07, 0.98, 0.08, 0.9, 0.22, 0.12),
    "velocities": (0.06, 0.99, 0.1, 0.87, 0.08, 0.1),
    "trajectories": (0.07, 0.98, 0.07, 0.91, 0.3, 0.3),
}


def plot_all(res: Results, out: Path) -> list[Path]:
    """Write every plot of ``res`` into ``out``; returns the PNG paths."""
    plt = pyplot()
    paths: list[Path] = []
    try:
        for name in res.runs:
            paths.append(_errors(plt, res, name, out))
        for p in range(len(res.config.profiles)):
            paths.append(_velocities(plt, res, p, out))
            paths.append(_trajectories(plt, res, p, out))
    finally:
        plt.close("all")
    return paths


def _save(plt: Any, fig: Any, title: str, out: Path, kind: str, tag: str) -> Path:
    """Title ``fig``, give it the margins of its ``kind``, write it to
    ``out/<kind>_<tag>.png`` and close it; returns the path."""
    fig.suptitle(title)
    left, right, bottom, top, wspace, hspace = _MARGINS[kind]
    fig.subplots_adjust(
        left=left, right=right, bottom=bottom, top=top, wspace=wspace, hspace=hspace
    )
    path = out / f"{kind}_{tag}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _world(res: Results, p: int) -> int:
    return p * res.config.seeds


def _errors(plt: Any, res: Results, name: str, out: Path) -> Path:
    cfg, run = res.config, res.runs[name]
    P = len(cfg.profiles)
    fig, axes = plt.subplots(3, P, figsize=(4.2 * P, 7.5), sharex=True, squeeze=False)
    scale = (1.0, np.degrees(1.0), np.degrees(1.0))
    labels = ("e_d [m]", "e_β [°]", "e_θ [°]")
    for p, prof in enumerate(cfg.profiles):
        w = _world(res, p)
        for r in range(3):
            ax = axes[r, p]
            ax.axvspan(run.time[0], 0.0, color="0.92", lw=0)
            for f in range(run.err.shape[2]):
                ax.plot(run.time, scale[r] * run.err[:, w, f, r], lw=0.9, label=f"f{f + 1}")
            ax.grid(alpha=0.3)
            if p == 0:
                ax.set_ylabel(labels[r])
        axes[0, p].set_title(f"profile {p + 1}: {prof}")
        axes[-1, p].set_xlabel("t [s] (shaded: warm-up)")
    axes[0, 0].legend(ncol=5, fontsize=7, loc="upper right")
    title = f"{name}: formation errors at the origin (seed {cfg.base_seed + _world(res, 0)})"
    return _save(plt, fig, title, out, "errors", name)


def _velocities(plt: Any, res: Results, p: int, out: Path) -> Path:
    cfg = res.config
    names = list(res.runs)
    C = len(names)
    fig, axes = plt.subplots(2, C, figsize=(3.3 * C, 5.0), sharex=True, sharey="row", squeeze=False)
    w = _world(res, p)
    for c, name in enumerate(names):
        run = res.runs[name]
        keep = run.time >= 0.0
        t = run.time[keep]
        for r, (lo, label) in enumerate(((3, "v [m/s]"), (4, "ω [rad/s]"))):
            ax = axes[r, c]
            for f in range(run.vel.shape[2]):
                ax.plot(t, run.vel[keep, w, f, r], lw=0.8, label=f"f{f + 1}")
            ax.plot(t, run.leader[keep, w, lo], "k--", lw=1.0, label="leader")
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(label)
        axes[0, c].set_title(name, fontsize=9)
        axes[1, c].set_xlabel("t [s]")
    axes[0, 0].legend(ncol=2, fontsize=7)
    title = f"follower velocities, profile {p + 1}: {cfg.profiles[p]}"
    return _save(plt, fig, title, out, "velocities", cfg.profiles[p])


def _trajectories(plt: Any, res: Results, p: int, out: Path) -> Path:
    cfg = res.config
    names = list(res.runs)
    cols = min(3, len(names))
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 4.2 * rows), squeeze=False)
    w = _world(res, p)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, names):
        run = res.runs[name]
        lead = run.leader[:, w]
        ax.plot(lead[:, 0], lead[:, 1], "k-", lw=1.2, label="leader")
        for f in range(run.pose.shape[2]):
            ax.plot(run.pose[:, w, f, 0], run.pose[:, w, f, 1], lw=0.8, label=f"f{f + 1}")
        step = max(1, round(_SNAPSHOT / cfg.dt))
        for i in range(0, len(run.time), step):
            pts = np.vstack([lead[i, :2], run.pose[i, w, :, :2]])
            ax.plot(pts[:, 0], pts[:, 1], "o", ms=2.5, color="0.3")
            ax.plot(*lead[i, :2], "k^", ms=5)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    title = (
        f"trajectories (warm-up and profile {p + 1}: {cfg.profiles[p]}), "
        f"formation every {_SNAPSHOT:.0f} s"
    )
    return _save(plt, fig, title, out, "trajectories", cfg.profiles[p])
