"""Table 3.2 of the thesis: the formation-keeping controllers compared (SPEC §8).

``python -m baselines.controllers`` (or ``formation-baselines``) runs every expert of
:data:`controllers.EXPERTS` on the thesis's Chapter 3 experiment and writes a Markdown
table beside the thesis's values, CSVs and PNG plots.

The experiment (choices the thesis leaves open are marked *ours*):

* Five followers in ``table3_1`` on the ``open`` map, ``leader_info="communicated"``
  (the leader broadcasts x, y, θ, v, ω, a, α; no channel noise), motion and sensor noise
  at the env defaults (``--noise-off`` removes both), dt = 0.1 s.
* A 400-step warm-up at (v, ω) = (0.3 m/s, 0.05 rad/s), then profile 1–3 = ``vc_wc``,
  ``vc_wd``, ``vd_wd`` for 600 steps (*ours*: 60 s, one full period of the 60 s
  ω sine of profiles 2–3).
* All (profile, seed) worlds of one controller run in one vector env: world
  ``w = p·S + k`` (profile p, seed k of S) is seeded ``base_seed + w``, so every
  controller sees the same start poses *and* the same noise draws (a paired comparison).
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
import csv
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CONTROLLERS",
    "PROFILES",
    "THESIS_TABLE3_2",
    "ExperimentConfig",
    "ProfileSchedule",
    "Run",
    "main",
    "markdown_table",
    "metrics",
    "run_controller",
    "run_experiment",
    "summarize",
]

#: Controllers of the table, in the thesis's order, then the two hybrids.
CONTROLLERS: tuple[str, ...] = (
    "approx_linearization",
    "lyapunov",
    "static_fl",
    "dynamic_fl",
    "hybrid",
    "blended_hybrid",
)
#: The thesis's profiles 1–3 (SPEC §8).
PROFILES: tuple[str, ...] = ("vc_wc", "vc_wd", "vd_wd")
#: Table row label of the static controller measured at its offset point.
OFFSET_ROW = "static_fl @ offset"
_THESIS_NAME = {
    "approx_linearization": "controller 1",
    "lyapunov": "controller 2",
    "static_fl": "controller 3",
    OFFSET_ROW: "controller 3",
    "dynamic_fl": "controller 4",
}
#: The thesis's Table 3.2 (SPEC §8): (e_d [m], e_β [deg], e_θ [deg]) for the profile
#: average ("avg") and profile 1 ("vc_wc"). Its "mean" column is the mean of the three.
THESIS_TABLE3_2: dict[str, dict[str, tuple[float, float, float]]] = {
    "avg": {
        "controller 1": (0.1434, 4.9954, 15.9731),
        "controller 2": (0.3104, 6.3987, 16.1626),
        "controller 3": (0.2185, 3.7444, 16.5192),
        "controller 4": (0.3013, 4.4092, 16.2551),
    },
    "vc_wc": {
        "controller 1": (0.0533, 2.5741, 18.3964),
        "controller 2": (0.0718, 3.2726, 18.2408),
        "controller 3": (0.0128, 0.8470, 19.0622),
        "controller 4": (0.0166, 1.0526, 18.6247),
    },
}
#: Metric columns: key, header, unit, digits.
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


@dataclass(frozen=True, kw_only=True)
class ExperimentConfig:
    """What :func:`run_experiment` runs.

    Attributes:
        controllers: Expert names (see :data:`controllers.EXPERTS`).
        profiles: Leader profile names after the warm-up.
        seeds: Seeds per profile, S ≥ 1.
        base_seed: Seed of world 0; world w = p·S + k gets ``base_seed + w``.
        warmup_steps: Steps of the constant warm-up (v = 0.3 m/s, ω = 0.05 rad/s).
        steps: Steps of each profile, over which the metrics are taken.
        noise: Motion and sensor noise at the env defaults (False: none).
        dt: Control period [s].
    """

    controllers: tuple[str, ...] = CONTROLLERS
    profiles: tuple[str, ...] = PROFILES
    seeds: int = 3
    base_seed: int = 0
    warmup_steps: int = 400
    steps: int = 600
    noise: bool = True
    dt: float = 0.1  # [s]

    def __post_init__(self) -> None:
        from controllers import EXPERTS
        from formation_env.profiles import profile_command

        bad = [c for c in self.controllers if c not in EXPERTS]
        if bad or not self.controllers:
            raise ValueError(
                f"ExperimentConfig.controllers must be a non-empty subset of {sorted(EXPERTS)}, "
                f"got {list(self.controllers)!r}"
            )
        for p in self.profiles:
            try:
                profile_command(p, np.zeros(1))
            except ValueError:
                raise ValueError(
                    "ExperimentConfig.profiles must be deterministic profile names "
                    f"(vc_wc, vd_wc, vc_wd, vd_wd, mix, stop), got {p!r}"
                ) from None
        if not self.profiles:
            raise ValueError("ExperimentConfig.profiles must not be empty")
        for name, low in (("seeds", 1), ("steps", 1), ("warmup_steps", 0)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"ExperimentConfig.{name} must be an int >= {low}, got {value!r}")
        if not (isinstance(self.dt, (int, float)) and self.dt > 0):
            raise ValueError(f"ExperimentConfig.dt must be > 0 [s], got {self.dt!r}")

    @property
    def num_worlds(self) -> int:
        """Worlds per controller, P·S."""
        return len(self.profiles) * self.seeds

    def env_kwargs(self) -> dict[str, Any]:
        """FormationConfig fields of the vector env of one controller."""
        return {
            "scenario": "open",
            "formation": "table3_1",
            "n_followers": 5,
            "leader": ProfileSchedule(self.profiles, self.seeds),
            "leader_info": "communicated",
            "dt": self.dt,
            "warmup_steps": self.warmup_steps,
            "max_cycles": self.warmup_steps + self.steps + 1,  # no auto-reset inside a run
            "motion_noise": self.noise,
            "sensor_noise": self.noise,
        }


class ProfileSchedule:
    """Batched leader callable: world ``w`` drives profile ``profiles[w // seeds]``.

    Args:
        profiles: Deterministic profile names (``formation_env.profiles.profile_command``).
        seeds: Worlds per profile.
    """

    def __init__(self, profiles: Sequence[str], seeds: int) -> None:
        self.profiles = tuple(profiles)
        self.seeds = seeds
        self.__name__ = "+".join(self.profiles)

    def __call__(self, state: NDArray, t: NDArray) -> tuple[NDArray, NDArray]:
        """Commands ``(v, ω)`` [m/s, rad/s] of every world, shape (B,) each."""
        from formation_env.profiles import profile_command

        t = np.asarray(t, dtype=float)
        which = np.arange(len(t)) // self.seeds
        v, w = np.zeros_like(t), np.zeros_like(t)
        for p, name in enumerate(self.profiles):  # a few profiles, not a loop over worlds
            m = which == p
            v[m], w[m] = profile_command(name, t[m])
        return v, w


@dataclass
class Run:
    """Recorded truth of one controller in all its worlds (W = P·S), T = warm-up + steps + 1.

    Attributes:
        controller: Expert name.
        time: Profile time of each record, shape (T,) [s] (negative in the warm-up).
        leader: Leader [x, y, θ, v, ω], shape (T, W, 5).
        pose: Follower poses [x, y, θ], shape (T, W, N, 3).
        vel: Follower applied [v, ω], shape (T, W, N, 2).
        err: Follower (e_d, e_β, e_θ) at the origin, shape (T, W, N, 3) [m, rad, rad].
        slots: Desired (d^d, β^d, θ^d), shape (N, 3).
        offset: The static controller's offset o [m], or None for the other controllers.
        seconds: Wall time of the run [s].
    """

    controller: str
    time: NDArray
    leader: NDArray
    pose: NDArray
    vel: NDArray
    err: NDArray
    slots: NDArray
    offset: float | None = None
    seconds: float = 0.0


def run_controller(name: str, cfg: ExperimentConfig, progress: Any = None) -> Run:
    """Run one expert on every (profile, seed) world of ``cfg`` in one vector env.

    Args:
        name: Expert name.
        cfg: The experiment.
        progress: A tqdm-like bar (``update(n)``) advanced once per step, or None.

    Returns:
        The recorded :class:`Run`.
    """
    import formation_env
    from controllers import expert_policy

    t0 = time.perf_counter()
    env = formation_env.vector_env(num_envs=cfg.num_worlds, **cfg.env_kwargs())
    expert = expert_policy(name, env)
    expert.reset()
    total = cfg.warmup_steps + cfg.steps
    W, N = cfg.num_worlds, len(env.config.slots)
    leader = np.empty((total + 1, W, 5))
    pose = np.empty((total + 1, W, N, 3))
    vel = np.empty((total + 1, W, N, 2))
    err = np.empty((total + 1, W, N, 3))

    def record(i: int, info: dict[str, NDArray]) -> None:
        leader[i] = info["leader_state"][:, 0]  # every follower's leader is robot 0
        pose[i], vel[i], err[i] = info["pose"], info["velocity"], info["formation_error"]

    obs, info = env.reset(seed=cfg.base_seed)
    record(0, info)
    for i in range(1, total + 1):  # bounded: warm-up + profile steps
        obs, _, _, _, info = env.step(expert.act_batch(obs))
        if info["done"].any():  # max_cycles = total + 1, so never; guard the invariant
            raise RuntimeError(f"world reset inside the run at step {i}")
        record(i, info)
        if progress is not None:
            progress.update(1)
    gains = expert.controller.gains
    return Run(
        controller=name,
        time=(np.arange(total + 1) - cfg.warmup_steps) * cfg.dt,
        leader=leader,
        pose=pose,
        vel=vel,
        err=err,
        slots=np.asarray(env.config.slots, dtype=float),
        offset=float(gains.offset) if name == "static_fl" else None,
        seconds=time.perf_counter() - t0,
    )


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

    win = slice(cfg.warmup_steps + 1, None)  # records after each profile step
    lp, lv = run.leader[win, :, None, :3], run.leader[win, :, None, 3:5]
    pose = run.pose[win]
    if at_offset:
        if run.offset is None:
            raise ValueError(f"at_offset needs the static_fl run, got {run.controller!r}")
        pose = offset_point(pose, run.offset)
        err = formation_errors(lp, pose, run.slots)
    else:
        err = run.err[win]
    e_ach = achievable_orientation_error(lp, pose, lv, run.slots)
    e_p = np.linalg.norm(pose[..., :2] - slot_position(lp, run.slots), axis=-1)
    acc = np.diff(run.vel[cfg.warmup_steps :], axis=0) / cfg.dt  # (steps, W, N, 2)

    def rms(x: NDArray) -> NDArray:
        return np.sqrt(np.mean(np.square(x), axis=0))

    out = {
        "e_d": rms(err[..., 0]),
        "e_beta": np.degrees(rms(err[..., 1])),
        "e_theta": np.degrees(rms(err[..., 2])),
        "e_theta_ach": np.degrees(rms(e_ach)),
        "e_p": rms(e_p),
        "v_dot": rms(acc[..., 0]),
        "w_dot": rms(acc[..., 1]),
    }
    P, S = len(cfg.profiles), cfg.seeds
    return {k: v.reshape(P, S, -1) for k, v in out.items()}


def summarize(per_follower: dict[str, NDArray]) -> dict[str, dict[str, tuple[float, float]]]:
    """Follower-averaged metrics, mean ± std over seeds, per profile index and ``"avg"``.

    Args:
        per_follower: :func:`metrics` output, arrays shape (P, S, N).

    Returns:
        ``{profile_index_or_"avg": {metric: (mean, std)}}`` with profile indices as str.
    """
    avg = {k: v.mean(axis=-1) for k, v in per_follower.items()}  # (P, S)
    avg["formation_error"] = (avg["e_d"] + avg["e_beta"] + avg["e_theta"]) / 3.0  # thesis column
    P = next(iter(avg.values())).shape[0]
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for p in range(P):
        out[str(p)] = {k: (float(v[p].mean()), float(v[p].std())) for k, v in avg.items()}
    out["avg"] = {
        k: (float(v.mean(axis=0).mean()), float(v.mean(axis=0).std())) for k, v in avg.items()
    }
    return out


@dataclass
class Results:
    """Everything :func:`run_experiment` produced."""

    config: ExperimentConfig
    runs: dict[str, Run]
    per_follower: dict[str, dict[str, NDArray]]  # row label → metric → (P, S, N)
    summary: dict[str, dict[str, dict[str, tuple[float, float]]]]  # row → profile → metric
    seconds: float


def run_experiment(cfg: ExperimentConfig, *, progress: bool = True) -> Results:
    """Run every controller of ``cfg`` and compute the table's metrics.

    Args:
        cfg: The experiment.
        progress: Show a tqdm bar on stderr.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    total = len(cfg.controllers) * (cfg.warmup_steps + cfg.steps)
    runs: dict[str, Run] = {}
    per_follower: dict[str, dict[str, NDArray]] = {}
    with tqdm(
        total=total,
        desc="Table 3.2",
        unit="step",
        disable=not progress,
        mininterval=0.5,
        file=sys.stderr,
    ) as bar:
        for name in cfg.controllers:
            bar.set_postfix_str(name)
            run = runs[name] = run_controller(name, cfg, bar)
            per_follower[name] = metrics(run, cfg)
            if run.offset is not None:
                per_follower[OFFSET_ROW] = metrics(run, cfg, at_offset=True)
    summary = {row: summarize(m) for row, m in per_follower.items()}
    return Results(cfg, runs, per_follower, summary, time.perf_counter() - t0)


# ---------------------------------------------------------------------- output
def _cell(ms: tuple[float, float], digits: int, seeds: int) -> str:
    mean, std = ms
    return f"{mean:.{digits}f}" if seeds == 1 else f"{mean:.{digits}f} ± {std:.{digits}f}"


def _thesis_cells(row: str, profile: str) -> list[str]:
    vals = THESIS_TABLE3_2.get(profile, {}).get(_THESIS_NAME.get(row, ""))
    if vals is None:
        return ["–"] * 4
    return [f"{vals[0]:.4f}", f"{vals[1]:.4f}", f"{vals[2]:.4f}", f"{sum(vals) / 3:.4f}"]


def markdown_table(res: Results) -> str:
    """The table as Markdown: one section per profile and the average, thesis beside ours."""
    cfg = res.config
    rows = list(res.summary)
    head = [
        "controller",
        *(h for _, h, _ in COLUMNS[:4]),
        "thesis e_d",
        "thesis e_β",
        "thesis e_θ",
        "thesis f.e.",
        *(h for _, h, _ in COLUMNS[4:]),
    ]
    lines: list[str] = []
    sections = [("avg", "average of profiles " + ", ".join(cfg.profiles))] + [
        (str(p), f"profile {p + 1}: {name}") for p, name in enumerate(cfg.profiles)
    ]
    for key, title in sections:
        thesis_key = key if key == "avg" else cfg.profiles[int(key)]
        lines += [f"#### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in rows:
            s = res.summary[row][key]
            ours = [_cell(s[k], d, cfg.seeds) for k, _, d in COLUMNS]
            lines.append(
                "| "
                + " | ".join([row, *ours[:4], *_thesis_cells(row, thesis_key), *ours[4:]])
                + " |"
            )
        lines.append("")
    return "\n".join(lines)


def write_csv(res: Results, out: Path) -> tuple[Path, Path]:
    """Write per-seed/per-follower rows and the mean ± std summary; returns both paths."""
    cfg = res.config
    raw = out / "table3_2_per_follower.csv"
    with raw.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", "profile", "seed", "follower", *METRICS[:3], *METRICS[4:]])
        for row, m in res.per_follower.items():
            keys = [k for k in METRICS if k != "formation_error"]
            P, S, N = m["e_d"].shape
            for p in range(P):
                for k in range(S):
                    for f in range(N):
                        w.writerow(
                            [
                                row,
                                cfg.profiles[p],
                                cfg.base_seed + p * S + k,
                                f,
                                *(f"{m[key][p, k, f]:.6g}" for key in keys),
                            ]
                        )
    summ = out / "table3_2.csv"
    with summ.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "controller",
                "profile",
                "seeds",
                *(f"{k}_{s}" for k in METRICS for s in ("mean", "std")),
                "thesis_e_d",
                "thesis_e_beta_deg",
                "thesis_e_theta_deg",
            ]
        )
        for row, by_profile in res.summary.items():
            for key, s in by_profile.items():
                name = "avg" if key == "avg" else cfg.profiles[int(key)]
                thesis = THESIS_TABLE3_2.get(name, {}).get(_THESIS_NAME.get(row, ""), ("",) * 3)
                w.writerow(
                    [row, name, cfg.seeds, *(f"{v:.6g}" for k in METRICS for v in s[k]), *thesis]
                )
    return summ, raw


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="formation-baselines",
        description=(
            "Reproduce the thesis's Table 3.2: the formation-keeping controllers on five "
            "followers in table3_1, warm-up then profiles vc_wc, vc_wd, vd_wd, with the "
            "leader state communicated. Prints a Markdown table beside the thesis's values "
            "and writes CSVs and PNG plots to --out."
        ),
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/controllers"),
        help="output directory (default: %(default)s)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small run for demos and tests: 1 seed, 150 warm-up + 200 profile steps "
        "(--seeds/--steps/--warmup still override)",
    )
    p.add_argument("--seeds", type=int, default=None, help="seeds per profile (default: 3)")
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="steps of each profile after the warm-up (default: 600 = 60 s)",
    )
    p.add_argument(
        "--warmup",
        type=int,
        default=None,
        help="warm-up steps at v=0.3 m/s, omega=0.05 rad/s (default: 400)",
    )
    p.add_argument(
        "--base-seed",
        type=int,
        default=0,
        help="seed of world 0; world p*S+k gets base+p*S+k (default: %(default)s)",
    )
    p.add_argument("--noise-off", action="store_true", help="switch motion and sensor noise off")
    p.add_argument(
        "--controllers",
        nargs="+",
        default=list(CONTROLLERS),
        metavar="NAME",
        help=f"experts to compare (default: {' '.join(CONTROLLERS)})",
    )
    p.add_argument(
        "--profiles",
        nargs="+",
        default=list(PROFILES),
        metavar="NAME",
        help=f"leader profiles after the warm-up (default: {' '.join(PROFILES)})",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (``formation-baselines``); returns the exit status."""
    args = _parser().parse_args(argv)
    quick = {"seeds": 1, "steps": 200, "warmup_steps": 150} if args.quick else {}
    chosen = {"seeds": args.seeds, "steps": args.steps, "warmup_steps": args.warmup}
    overrides = {**quick, **{k: v for k, v in chosen.items() if v is not None}}
    t0 = time.perf_counter()
    try:
        cfg = ExperimentConfig(
            controllers=tuple(args.controllers),
            profiles=tuple(args.profiles),
            base_seed=args.base_seed,
            noise=not args.noise_off,
            **overrides,
        )
    except ValueError as exc:
        _parser().error(str(exc))
    res = run_experiment(cfg, progress=not args.no_progress)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(res)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    header = (
        f"### Table 3.2 — {len(cfg.controllers)} controllers × {len(cfg.profiles)} profiles × "
        f"5 followers × {cfg.seeds} seed(s); warm-up {cfg.warmup_steps} steps, "
        f"{cfg.steps} profile steps, dt {cfg.dt} s, noise {'on' if cfg.noise else 'off'}, "
        f"leader communicated\n\n"
        "Ours: mean ± std over seeds of the follower-averaged RMS, over the profile phase, at "
        "the robot's origin (`static_fl @ offset`: at its offset point). Thesis values from "
        "SPEC §8 (only the average and profile 1 are known).\n"
    )
    (out / "table3_2.md").write_text(header + "\n" + table)
    summ, raw = write_csv(res, out)
    t_sim = time.perf_counter() - t0
    pngs: list[Path] = []
    if not args.no_plots:
        from baselines.controller_plots import plot_all

        pngs = plot_all(res, out)
    elapsed = time.perf_counter() - t0
    print(header)
    print(table)
    print(
        f"wrote {summ}, {raw}, {out / 'table3_2.md'}" + (f" and {len(pngs)} PNGs" if pngs else "")
    )
    print(
        f"elapsed {elapsed:.1f} s (runs + metrics {t_sim:.1f} s, plots {elapsed - t_sim:.1f} s; "
        f"1-min load average {load:.2f} on {os.cpu_count()} CPUs)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
