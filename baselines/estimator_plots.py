"""PNG plots of the Tables 4.1–4.4 runs (:mod:`baselines.estimators`), matplotlib Agg.

``fig4_<filter>_<noise>.png`` (the thesis's Figs. 4.1–4.4, one per filter and process
noise preset), for follower 1 of the first seed of the hardest profile run (``vd_wd``
if present, else the first), profile phase only:

* true vs estimated leader v and ω;
* the state errors: d, β, θ of the estimate (as in the tables) and the raw measurement's
  d for reference;
* the formation errors e_d and e_β of the hybrid expert fed by this filter (through the
  wrapper) and fed the communicated truth.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from baselines.report import pyplot
from formation_env.leader_state import OMEGA, V

if TYPE_CHECKING:
    from baselines.estimators import FilterBench

__all__ = ["plot_all"]


def plot_all(res: FilterBench, out: Path, *, errors: Callable[..., Any]) -> list[Path]:
    """Write every plot of ``res`` into ``out``; returns the PNG paths.

    Args:
        res: The bench.
        out: The folder.
        errors: ``errors(est, rec) -> {metric: (T, W, N)}`` of an estimate, and
            ``errors(None, rec)`` of the raw measurement (the runner's error functions).
    """
    plt = pyplot()
    paths: list[Path] = []
    try:
        for noise, table in res.estimation.items():
            for name in table.runs:
                paths.append(_figure(plt, res, noise, name, out, errors))
    finally:
        plt.close("all")
    return paths


def _figure(
    plt: Any, res: FilterBench, noise: str, name: str, out: Path, errors: Callable[..., Any]
) -> Path:
    cfg, rec = res.config, res.recording
    prof = "vd_wd" if "vd_wd" in cfg.profiles else cfg.profiles[0]
    w, f = cfg.profiles.index(prof) * cfg.seeds, 0
    win = slice(cfg.warmup_steps + 1, None)
    t = rec.time[win]
    run = res.estimation[noise].runs[name]
    est, tru = run.mean[win, w, f], rec.leader[win, w, f]
    sd = np.sqrt(run.var[win, w, f])
    err = errors(run.mean, rec)
    m_err = errors(None, rec)
    fig, ax = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    for i, (j, lab, unit) in enumerate(((V, "v", "m/s"), (OMEGA, "ω", "rad/s"))):
        ax[i].plot(t, tru[:, j], "k-", lw=1.5, label=f"true {lab}")
        ax[i].plot(t, est[:, j], "C0-", lw=1.0, label=f"{name} estimate")
        ax[i].fill_between(
            t,
            est[:, j] - 2 * sd[:, j],
            est[:, j] + 2 * sd[:, j],
            color="C0",
            alpha=0.2,
            label="±2σ",
        )
        ax[i].set_ylabel(f"{lab} [{unit}]")
        ax[i].legend(loc="upper right", fontsize=8)
    ax[2].plot(t, m_err["d"][win, w, f], color="0.7", lw=0.8, label="d, raw measurement")
    ax[2].plot(t, err["d"][win, w, f], "C1-", lw=1.0, label="d [m]")
    ax[2].plot(t, err["beta"][win, w, f], "C2-", lw=1.0, label="β [rad]")
    ax[2].plot(t, err["theta"][win, w, f], "C3-", lw=1.0, label="θ [rad]")
    ax[2].axhline(0.0, color="k", lw=0.5)
    ax[2].set_ylabel("estimation error")
    ax[2].legend(loc="upper right", fontsize=8, ncol=2)
    loop = res.formation[noise].runs.get(name)
    if loop is not None:
        ax[3].plot(t, loop[win, w, f, 0], "C0-", lw=1.0, label=f"e_d [m], fed by {name}")
        ax[3].plot(t, loop[win, w, f, 1], "C4-", lw=1.0, label=f"e_β [rad], fed by {name}")
    ax[3].plot(t, rec.err[win, w, f, 0], "k--", lw=0.8, label="e_d [m], communicated truth")
    ax[3].plot(t, rec.err[win, w, f, 1], "k:", lw=0.8, label="e_β [rad], communicated truth")
    ax[3].axhline(0.0, color="k", lw=0.5)
    ax[3].set_ylabel("formation error")
    ax[3].set_xlabel("profile time t [s]")
    ax[3].legend(loc="upper right", fontsize=8, ncol=2)
    fig.suptitle(
        f"{name.upper()}, process noise '{noise}', profile {prof}, follower 1, "
        f"seed {cfg.base_seed + w}, dt {cfg.dt} s"
    )
    fig.tight_layout()
    path = out / f"fig4_{name}_{noise}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
