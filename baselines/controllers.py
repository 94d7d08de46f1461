"""Table 3.2 of the thesis: the formation-keeping controllers compared (§3.3.3).

``python -m baselines.controllers`` (or ``formation-baselines``) runs every expert of
:data:`~baselines.experiment.CONTROLLERS` on the experiment of
:mod:`baselines.experiment` and writes a Markdown table beside the thesis's values
(:data:`baselines.thesis.TABLE3_2`), CSVs and PNG plots.

The experiment (choices the thesis leaves open are marked *ours*):

* Five followers in ``table3_1``, ``leader_info="communicated"`` (the leader broadcasts
  x, y, θ, v, ω, a, α; no channel noise), motion and sensor noise at the env defaults
  (``--noise-off`` removes both), dt = 0.1 s.
* A 400-step warm-up, then profile 1–3 = ``vc_wc``, ``vc_wd``, ``vd_wd`` for 600 steps
  (*ours*: 60 s, one full period of the 60 s ω sine of profiles 2–3); one vector env
  per controller, paired worlds.
* Metrics over the profile phase only (*ours*: the warm-up absorbs the spawn transient):
  RMS of e_d [m], e_β [deg], e_θ [deg] per follower, averaged over the followers; the
  thesis's "formation error" column, the plain mean (e_d + e_β + e_θ)/3 of those three
  numbers in mixed units; e_θ against the achievable heading
  (:func:`controllers.achievable_orientation_error`); the RMS distance ‖e_p‖ [m] of the
  robot from its slot; and the smoothness of the followers' applied velocities, RMS of
  dv/dt [m/s²] and dω/dt [rad/s²]. Per profile, and "avg" = the mean of the three
  profiles; mean ± std over seeds (std with ddof = 0, 0 for one seed).
* Metrics are taken at each robot's origin; ``static_fl`` is also reported at its
  offset point (o = 0.3 m ahead), which is the point it converges.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import report
from baselines.controller_plots import plot_all
from baselines.experiment import (
    CONTROLLERS,
    ExperimentConfig,
    ProfileSchedule,
    Results,
    Run,
    progress_bar,
    rms,
    run_controller,
)
from baselines.experiment import summarize as summarize_rows
from baselines.thesis import TABLE3_2, TABLE3_2_CONTROLLER
from baselines.thesis import TABLE3_2_PROFILES as PROFILES

__all__ = [
    "COLUMNS",
    "CONTROLLERS",
    "OFFSET_ROW",
    "PROFILES",
    "ExperimentConfig",
    "ProfileSchedule",
    "Results",
    "Run",
    "config",
    "main",
    "markdown_table",
    "metrics",
    "noise_text",
    "parser",
    "run_controller",
    "run_experiment",
    "run_experts",
    "summarize",
    "write_csv",
]

#: Table row label of the static controller measured at its offset point.
OFFSET_ROW = "static_fl @ offset"
#: Metric columns: key, header, digits.
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("e_d", "e_d [m]", 4),
    ("e_beta", "e_β [°]", 2),
    ("e_theta", "e_θ [°]", 2),
    ("formation_error", "formation error", 3),
    ("e_theta_ach", "e_θ vs achievable [°]", 2),
    ("e_p", "‖e_p‖ [m]", 4),
    ("v_dot", "RMS v̇ [m/s²]", 4),
    ("w_dot", "RMS ω̇ [rad/s²]", 4),
)
METRICS: tuple[str, ...] = tuple(c[0] for c in COLUMNS)
#: Sizes of ``--quick``.
QUICK = {"seeds": 1, "steps": 200, "warmup_steps": 150}
#: The thesis's "formation error": the mean of the follower-averaged e_d, e_β, e_θ.
FORMATION_ERROR = {"formation_error": lambda a: (a["e_d"] + a["e_beta"] + a["e_theta"]) / 3.0}


def metrics(run: Run, cfg: ExperimentConfig, *, at_offset: bool = False) -> dict[str, NDArray]:
    """Per-follower RMS metrics over the profile phase, each shape (P, S, N).

    Angles in degrees. ``formation_error`` is left out here (it is a mean of
    follower-averaged values, see :func:`summarize`).

    Args:
        run: A recorded run.
        cfg: Its experiment.
        at_offset: Measure at the offset point ``p + o (cos θ, sin θ)`` (static_fl only).

    Raises:
        ValueError: ``at_offset`` for a run without an offset point.
    """
    from controllers import achievable_orientation_error
    from controllers.static_fl import offset_point
    from formation_env.geometry import formation_errors, slot_position

    lead = cfg.profile_phase(run.leader)[:, :, None]  # (steps, W, 1, 5)
    lp, lv = lead[..., :3], lead[..., 3:5]
    pose = cfg.profile_phase(run.pose)
    if at_offset:
        if run.offset is None:
            raise ValueError(f"at_offset needs the static_fl run, got {run.controller!r}")
        pose = offset_point(pose, run.offset)
        err = formation_errors(lp, pose, run.slots)
    else:
        err = cfg.profile_phase(run.err)
    e_ach = achievable_orientation_error(lp, pose, lv, run.slots)
    e_p = np.linalg.norm(pose[..., :2] - slot_position(lp, run.slots), axis=-1)
    acc = np.diff(run.vel[cfg.warmup_steps :], axis=0) / cfg.dt  # (steps, W, N, 2)
    out = {
        "e_d": rms(err[..., 0]),
        "e_beta": np.degrees(rms(err[..., 1])),
        "e_theta": np.degrees(rms(err[..., 2])),
        "e_theta_ach": np.degrees(rms(e_ach)),
        "e_p": rms(e_p),
        "v_dot": rms(acc[..., 0]),
        "w_dot": rms(acc[..., 1]),
    }
    return {k: cfg.per_world(v) for k, v in out.items()}


def summarize(per_follower: dict[str, NDArray]) -> dict[str, dict[str, tuple[float, float]]]:
    """:func:`baselines.experiment.summarize` with the thesis's formation error column."""
    return summarize_rows(per_follower, FORMATION_ERROR)


def run_experts(cfg: ExperimentConfig, bar: Any = None) -> Results:
    """Run every controller of ``cfg``; rows: each controller, and static_fl at its offset."""
    res = Results(cfg, combine=FORMATION_ERROR)
    for name in cfg.controllers:
        if bar is not None:
            bar.set_postfix_str(name)
        run = run_controller(name, cfg, bar)
        res.add(name, metrics(run, cfg), run)
        if run.offset is not None:
            res.add(OFFSET_ROW, metrics(run, cfg, at_offset=True))
    return res


def run_experiment(cfg: ExperimentConfig, *, progress: bool = True) -> Results:
    """Run every controller of ``cfg`` and compute the table's metrics (tqdm bar on stderr)."""
    t0 = time.perf_counter()
    with progress_bar(len(cfg.controllers) * cfg.total_steps, "Table 3.2", progress) as bar:
        res = run_experts(cfg, bar)
    res.seconds = time.perf_counter() - t0
    return res


def _thesis(row: str, profile: str) -> tuple[float, float, float] | None:
    """The thesis's (e_d, e_β, e_θ) of ``row`` on ``profile`` (or "avg"), None if unknown."""
    expert = "static_fl" if row == OFFSET_ROW else row
    return TABLE3_2.get(profile, {}).get(TABLE3_2_CONTROLLER.get(expert, ""))


def markdown_table(res: Results) -> str:
    """The table as Markdown: one section per profile and the average, thesis beside ours."""
    cfg = res.config
    head = ["controller", *(h for _, h, _ in COLUMNS[:4])]
    head += [
        "thesis e_d",
        "thesis e_β",
        "thesis e_θ",
        "thesis f.e.",
        *(h for _, h, _ in COLUMNS[4:]),
    ]
    lines: list[str] = []
    for key, name in cfg.sections()[-1:] + cfg.sections()[:-1]:
        title = (
            "average of profiles " + ", ".join(cfg.profiles)
            if key == "avg"
            else f"profile {int(key) + 1}: {name}"
        )
        lines += [f"#### {title}", "", *report.table_head(head)]
        for row, by_profile in res.summary.items():
            ours = [report.cell(by_profile[key][k], d, cfg.seeds) for k, _, d in COLUMNS]
            vals = _thesis(row, name)
            thesis = ["–"] * 4 if vals is None else [f"{v:.4f}" for v in (*vals, sum(vals) / 3)]
            lines.append(report.row([row, *ours[:4], *thesis, *ours[4:]]))
        lines.append("")
    return "\n".join(lines)


def write_csv(res: Results, out: Path) -> tuple[Path, Path]:
    """Write the mean ± std summary and the per-seed/per-follower rows; returns both paths."""
    cfg = res.config
    keys = [k for k in METRICS if k != "formation_error"]
    raw = report.write_csv(
        out / "table3_2_per_follower.csv",
        ["controller", "profile", "seed", "follower", *keys],
        report.follower_rows(cfg, res.per_follower, keys),
    )
    rows = [
        [
            row,
            name,
            cfg.seeds,
            *report.summary_values(by[key], METRICS),
            *(_thesis(row, name) or ("",) * 3),
        ]
        for row, by in res.summary.items()
        for key, name in cfg.sections()
    ]
    head = [
        "controller",
        "profile",
        "seeds",
        *(f"{k}_{s}" for k in METRICS for s in ("mean", "std")),
    ]
    summ = report.write_csv(
        out / "table3_2.csv", [*head, "thesis_e_d", "thesis_e_beta_deg", "thesis_e_theta_deg"], rows
    )
    return summ, raw


def parser(prog: str, description: str, out: Path) -> argparse.ArgumentParser:
    """The options of a Table 3.2 experiment (shared with :mod:`baselines.compare`)."""
    p = report.experiment_parser(
        prog,
        description,
        ExperimentConfig(),
        out=out,
        quick="small run for demos and tests: 1 seed, 150 warm-up + 200 profile steps "
        "(--seeds/--steps/--warmup still override)",
    )
    p.add_argument("--noise-off", action="store_true", help="switch motion and sensor noise off")
    report.add_names(p, "--controllers", CONTROLLERS, "experts to compare")
    return p


def config(parser: argparse.ArgumentParser, args: argparse.Namespace) -> ExperimentConfig:
    """The experiment of the options of :func:`parser` (a bad value exits, status 2)."""
    return report.config_from_args(
        parser,
        args,
        ExperimentConfig,
        QUICK,
        controllers=tuple(args.controllers),
        motion_noise=not args.noise_off,
        sensor_noise=not args.noise_off,
    )


def noise_text(cfg: ExperimentConfig) -> str:
    """``"on"``, ``"off"`` or ``"motion on, sensor off"`` (and the reverse)."""
    m, s = ("on" if n else "off" for n in (cfg.motion_noise, cfg.sensor_noise))
    return m if m == s else f"motion {m}, sensor {s}"


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (``formation-baselines``); returns the exit status."""
    p = parser(
        "formation-baselines",
        "Reproduce the thesis's Table 3.2: the formation-keeping controllers on five followers "
        "in table3_1, warm-up then profiles vc_wc, vc_wd, vd_wd, with the leader state "
        "communicated. Prints a Markdown table beside the thesis's values and writes CSVs and "
        "PNG plots to --out.",
        Path("results/controllers"),
    )
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    cfg = config(p, args)
    res = run_experiment(cfg, progress=not args.no_progress)
    header = (
        f"### Table 3.2 — {len(cfg.controllers)} controllers × {len(cfg.profiles)} profiles × "
        f"5 followers × {cfg.seeds} seed(s); warm-up {cfg.warmup_steps} steps, "
        f"{cfg.steps} profile steps, dt {cfg.dt} s, noise {noise_text(cfg)}, "
        "leader communicated\n\n"
        "Ours: mean ± std over seeds of the follower-averaged RMS, over the profile phase, at "
        "the robot's origin (`static_fl @ offset`: at its offset point). Thesis values from "
        "its Table 3.2 (only the average and profile 1 survive in its text).\n"
    )
    report.publish(
        args,
        "table3_2.md",
        header,
        markdown_table(res),
        t0=t0,
        files=lambda out: write_csv(res, out),
        plots=lambda out: plot_all(res, out),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
