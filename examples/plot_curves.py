"""Plot learning curves (``<model>.curve.csv`` of ``examples/train_task_ppo.py``):
success rate and RMS e_d against env-steps, the mean ± std over the seeds of a group.

::

    python examples/plot_curves.py --group keep runs/ppo_keep_s0.zip.curve.csv \\
        --group keep_measured runs/ppo_keep_measured_s0.zip.curve.csv --out curves.png

Seeds of a group are put on the env-steps of its shortest run (linear interpolation).
``--summary CSV`` also writes those means and stds (one row per group and env-step);
``--ref LABEL E_D`` draws a reference e_d (e.g. the best expert's) as a dashed line;
``--seeds`` names the episodes the curves score (the axis label; default training seeds).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def read_curve(path: Path) -> dict[str, np.ndarray]:
    """The columns of a curve CSV as float arrays."""
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"curve {path} has no rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def mean_std(
    curves: list[dict[str, np.ndarray]], key: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``key`` of every curve on the env-steps of the shortest one: (grid, mean, std)."""
    grid = min((c["env_steps"] for c in curves), key=lambda s: s[-1])
    ys = np.array([np.interp(grid, c["env_steps"], c[key]) for c in curves])
    return grid, ys.mean(axis=0), ys.std(axis=0)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description="Learning curves, mean ± std over seeds.")
    p.add_argument("--group", nargs="+", action="append", required=True,
                   metavar=("LABEL", "CSV"), help="a label, then one curve CSV per seed")
    p.add_argument("--out", type=Path, required=True, help="PNG path")
    p.add_argument("--summary", type=Path, default=None, help="CSV of the means and stds")
    p.add_argument("--ref", nargs=2, action="append", default=[], metavar=("LABEL", "E_D"),
                   help="a reference RMS e_d [m], drawn dashed")
    p.add_argument("--seeds", default="training seeds",
                   help="which episodes the curves score, for the axis label")
    args = p.parse_args(argv)
    for g in args.group:
        if len(g) < 2:
            p.error(f"--group needs a label and at least one CSV, got {g}")
    refs = []
    for label, value in args.ref:
        try:
            refs.append((label, float(value)))
        except ValueError:
            p.error(f"--ref {label!r} needs an e_d in metres, got {value!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    rows: list[list[object]] = []
    for label, *paths in args.group:
        curves = [read_curve(Path(x)) for x in paths]
        stats = {}
        for ax, key in zip(axes, ("success_rate", "rms_e_d")):
            grid, mean, std = stats[key] = mean_std(curves, key)
            ax.plot(grid, mean, label=f"{label} ({len(curves)} seed{'s' * (len(curves) > 1)})")
            ax.fill_between(grid, mean - std, mean + std, alpha=0.25)
        grid = stats["rms_e_d"][0]
        for i, step in enumerate(grid):
            rows.append([label, len(curves), int(step),
                         *(f"{stats[k][j][i]:.6g}" for k in ("success_rate", "rms_e_d")
                           for j in (1, 2))])
    for label, value in refs:
        axes[1].axhline(value, ls="--", lw=1, color="k", alpha=0.6)
        axes[1].annotate(label, (0.99, value), xycoords=("axes fraction", "data"), ha="right",
                         fontsize=7, va="bottom")
    axes[0].set_ylabel(f"success rate ({args.seeds})")
    axes[0].set_ylim(-0.05, 1.05)
    axes[1].set_ylabel("RMS e_d [m]")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("env-steps")
        ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    if args.summary is not None:
        with args.summary.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["group", "seeds", "env_steps", "success_mean", "success_std",
                        "rms_e_d_mean", "rms_e_d_std"])
            w.writerows(rows)
        print(f"wrote {args.summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
