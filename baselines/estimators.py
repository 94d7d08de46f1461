"""Tables 4.1–4.4 of the thesis: the leader-state filters compared (§4.3–4.5).

``python -m baselines.estimators`` runs every filter of :data:`estimators.FILTERS` on
the leader profiles at dt = 0.5 s, once with the tuned process noise (the estimator
wrappers' default, the one the filters are judged at) and once with the thesis's, and
writes Markdown tables beside the thesis's numbers
(:data:`baselines.thesis.TABLES4`, laid out by :mod:`baselines.estimator_tables`), CSVs
and PNG plots like Figs. 4.1–4.4.

The experiment (choices the thesis leaves open are marked *ours*):

* Five followers in ``table3_1`` on the ``open`` map, dt = 0.5 s, the thesis's
  measurement noise (σ 0.1 m, 5°, 5°; env default ``sensor_noise``), the followers'
  own poses measured with σ 0.02 m, 1° (env default). *Ours*: no wheel slip
  (``motion_noise=False``) so that the leader drives its profile exactly, as the
  thesis's simulated leader did; ``--motion-noise`` puts the env's slip back (it is a
  random walk on the leader's pose that Eq. 4.1's noise does not model).
* A warm-up of 80 steps (40 s), then each profile for 480 steps (240 s, one full cycle
  of ``mix``); paired worlds (:mod:`baselines.experiment`).
* **Estimation** (Tables 4.1–4.4). One vector env with the leader state communicated
  drives the followers with the hybrid expert on the true leader state and records
  every follower's measurement, visibility flag, measured own pose and the truth. Each
  filter then runs batched over those recordings: one ``predict``/``update`` call per
  step covers all W·N = (profiles × seeds × 5) followers. Filters start at reset like
  :class:`estimators.VectorLeaderStateEstimator`: position and heading from the first
  measurement, v = ω = 0, σ = (0.3 m/s, 0.2 rad/s, 0.3 m, 0.3 m, 0.2 rad).
* Errors over the profile phase, per follower, then averaged over followers; mean ± std
  over seeds (ddof = 0). ``v, ω, θ``: estimate − truth (θ wrapped). ``d`` and ``β``
  (*ours*, the thesis does not define them): the range ``‖p̂_l − p_f‖`` and the
  formation bearing ``β = −θ_l + π + atan2(y_l − y_f, x_l − x_f)`` (§3.2.2) of the
  *estimated* leader pose (p̂_l, θ̂_l) seen from the *true* follower position p_f,
  minus the same of the true leader pose: the errors of the d and β the controller is
  fed. ``pos``: ‖p̂_l − p_l‖. The ``measurement`` row is the raw measurement turned into
  a leader pose with the measured own pose (what the expert sees without a filter).
* NEES ``eᵀ P⁻¹ e`` of the full state e = x̂ − x (n = 5) per follower-step: its mean
  and the fraction of follower-steps inside the χ²₅ 95 % interval [0.831, 12.83].
* Compute cost: wall time of the batched ``predict`` + ``update`` calls divided by
  the follower-steps, µs per filter-step (batch W·N; 2 shared cores, load printed).
* **Formation** (the hybrid expert fed by each filter): a vector env with
  ``leader_info="measured"`` wrapped in :class:`estimators.VectorLeaderStateEstimator`
  (the same filter and noise), driven by ``controllers.expert_policy("hybrid")`` on the
  ``leader_estimate`` field (its ω fed forward softer where ``leader_estimate_var``
  says it is uncertain, :data:`controllers.expert.FEEDFORWARD_SHRINKAGE`); RMS of e_d
  [m], e_β [°], e_θ [°]. The ``communicated truth`` row is the recording run itself
  (true leader state, no filter).
* The goal check, the ranking, the predicted-σ table and the thesis evidence are
  described in :mod:`baselines.estimator_tables`. Our profiles are the project's (the
  thesis's are lost), so a cell compares like-named profiles, not the same trajectories.

Measured (defaults, 5 seeds; ``python -m baselines.estimators``): at the tuned noise the
IMM is the best filter, ω RMS 0.0129 rad/s (single model 0.0206), NEES 4.4 (0.89 of the
follower-steps inside χ²₅'s interval), and the hybrid fed by it holds e_d 0.069 m (single
model 0.086; communicated truth 0.012). Its floor: the IMM's own σ of the range seen
from the follower is 0.040 m (RMS error 0.043 m), the e_d of a follower that held the
estimated slot exactly. At the thesis's noise the UKF on ``vc_wc`` is consistent (NEES
2.8) with σ_ω 3.7e-3 rad/s and σ_θ 0.024 rad: the thesis's 2.1–5.1e-4 and 5.7–6.3e-3 lie
at 0.06–0.27 of them. ``--sensor-scale 0.25 --noises thesis`` (a sensor 4× finer than
stated, the filters keeping the stated R) gives the EKF on ``vc_wc`` ω 5.8e-4 rad/s and
θ 6.4e-3 rad, the thesis's 5.1e-4 and 6.3e-3, while v (1.2e-3 vs 9.1e-3 m/s), d and β
fall below its values and the manoeuvring profiles stay inconsistent (NEES 185–590).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import report
from baselines.estimator_tables import MEAS_ROW, TRUTH_ROW, markdown, write_csv
from baselines.experiment import (
    ExperimentConfig,
    Results,
    make_policy_env,
    progress_bar,
    rms,
    rollout,
)
from baselines.thesis import TABLES4_PROFILES as PROFILES
from formation_env.kinematics import wrap_angle
from formation_env.leader_state import (
    N_ESTIMATED,
    OMEGA,
    POSE,
    THETA,
    V,
    X,
    Y,
    leader_pose_from_measurement,
)

__all__ = [
    "FILTER_ROWS",
    "NOISES",
    "PROFILES",
    "EstimationConfig",
    "FilterBench",
    "FilterRun",
    "Recording",
    "closed_loop",
    "estimation_errors",
    "main",
    "measurement_errors",
    "record",
    "run_experiment",
    "run_filter",
]

#: Filters in the thesis's order (Tables 4.1–4.4), then the project's extra ones.
FILTER_ROWS: tuple[str, ...] = ("ekf", "ukf", "cdkf", "sppf", "srukf", "srcdkf", "ckf", "imm")
#: Process-noise presets of :data:`estimators.NOISE_PRESETS`: tuned (judged), then thesis.
NOISES: tuple[str, ...] = ("tuned", "thesis")
#: χ²₅ 95 % interval of the NEES of a consistent filter (n = 5).
NEES_INTERVAL: tuple[float, float] = (0.8312116, 12.832502)
#: Sizes of ``--quick``.
QUICK = {"seeds": 1, "steps": 120, "warmup_steps": 40, "particles": 10}


@dataclass(frozen=True, kw_only=True)
class EstimationConfig(ExperimentConfig):
    """The experiment of Tables 4.1–4.4: the worlds at Chapter 4's settings, and the filters.

    Attributes (besides those of :class:`~baselines.experiment.ExperimentConfig`, whose
    defaults here are the thesis's dt = 0.5 s, no wheel slip, five profiles, 5 seeds,
    80 warm-up and 480 profile steps):
        controllers: The one expert that drives the recording and the closed loops.
        filters: Filter names (see :data:`estimators.FILTERS`).
        noises: Process-noise presets (``"tuned"``, ``"thesis"``).
        particles: Particles per SPPF.
        formation: Also run the closed loops (the expert fed by each filter).
        sensor_scale: As in the base; below 1 it asks what the thesis's sensor must have
            been (an ablation: the filters keep the thesis's R).
    """

    controllers: tuple[str, ...] = ("hybrid",)
    profiles: tuple[str, ...] = PROFILES
    seeds: int = 5
    warmup_steps: int = 80
    steps: int = 480
    dt: float = 0.5  # [s]
    motion_noise: bool = False
    filters: tuple[str, ...] = FILTER_ROWS
    noises: tuple[str, ...] = NOISES
    particles: int = 25
    formation: bool = True

    def __post_init__(self) -> None:
        from estimators import FILTERS, NOISE_PRESETS

        bad = [f for f in self.filters if f not in FILTERS]
        if bad or not self.filters:
            raise ValueError(
                f"EstimationConfig.filters must be a non-empty subset of {list(FILTERS)}, "
                f"got {list(self.filters)!r}"
            )
        bad = [n for n in self.noises if n not in NOISE_PRESETS]
        if bad or not self.noises:
            raise ValueError(
                f"EstimationConfig.noises must be a non-empty subset of {sorted(NOISE_PRESETS)}, "
                f"got {list(self.noises)!r}"
            )
        if len(self.controllers) != 1:
            raise ValueError(
                "EstimationConfig.controllers must name one expert (it drives the recording "
                f"and the closed loops), got {list(self.controllers)!r}"
            )
        super().__post_init__()
        self._check_ints(particles=2)

    @property
    def expert(self) -> str:
        """The expert that drives the recording and the closed loops."""
        return self.controllers[0]

    def filter_params(self, name: str, seed: int) -> dict[str, Any]:
        """Options of :func:`estimators.make_filter` for ``name`` (SPPF: particles, rng)."""
        return {"n_particles": self.particles, "rng": seed} if name == "sppf" else {}


@dataclass
class Recording:
    """Measurements and truth of every follower, T = total_steps + 1 records, W worlds, N followers.

    Attributes:
        time: Profile time of each record, shape (T,) [s] (negative in the warm-up).
        z: Measurements [range, bearing, θ_l − θ_f], shape (T, W, N, 3) [m, rad, rad].
        seen: Leader visible, shape (T, W, N).
        pose_meas: Measured own poses, shape (T, W, N, 3) [m, m, rad].
        pose: True follower poses, shape (T, W, N, 3).
        leader: True leader state [x, y, θ, v, ω] (the filters' order), shape (T, W, N, 5).
        err: Formation errors (e_d, e_β, e_θ) of the expert on the true leader state,
            shape (T, W, N, 3) [m, rad, rad].
        seconds: Wall time [s].
    """

    time: NDArray
    z: NDArray
    seen: NDArray
    pose_meas: NDArray
    pose: NDArray
    leader: NDArray
    err: NDArray
    seconds: float = 0.0


def _followers(env: Any) -> NDArray[np.intp]:
    return np.array([i for i, a in enumerate(env.agents) if a.startswith("follower_")])


def record(cfg: EstimationConfig, progress: Any = None) -> Recording:
    """Drive the followers with the expert on the communicated truth; record all.

    Args:
        cfg: The experiment.
        progress: A tqdm-like bar (``update(n)``), or None.
    """
    from controllers import expert_policy

    t0 = time.perf_counter()
    env = make_policy_env(cfg)
    L, fol = env.obs_layout, _followers(env)

    def take(obs: NDArray, info: dict[str, NDArray]) -> dict[str, NDArray]:
        rows = obs[:, fol].astype(float)
        return {
            "z": rows[..., L["leader_measurement"]],
            "seen": rows[..., L["leader_visible"]][..., 0] > 0.5,
            "pose_meas": rows[..., L["pose"]],
            "pose": info["pose"][:, fol],
            "leader": info["leader_state"][:, fol][..., :N_ESTIMATED],
            "err": info["formation_error"][:, fol],
        }

    rec = rollout(env, expert_policy(cfg.expert, env), cfg, take, progress)
    return Recording(time=cfg.times, seconds=time.perf_counter() - t0, **rec)


@dataclass
class FilterRun:
    """One filter over a recording.

    Attributes:
        mean: Posterior means [x, y, θ, v, ω], shape (T, W, N, 5).
        var: Posterior variances, shape (T, W, N, 5).
        nees: NEES per record, shape (T, W, N).
        var_d: Posterior variance of the range d = ‖p̂_l − p_f‖ seen from the true
            follower position, ``uᵀ P_xy u`` with u the unit line of sight, shape
            (T, W, N) [m²]: the e_d a follower that held the estimated slot exactly
            would have, as the filter predicts it.
        us_per_step: Wall time of predict + update per filter-step [µs].
    """

    mean: NDArray
    var: NDArray
    nees: NDArray
    var_d: NDArray
    us_per_step: float


def run_filter(name: str, noise: str, rec: Recording, cfg: EstimationConfig) -> FilterRun:
    """Run filter ``name`` at process noise ``noise`` batched over every follower of ``rec``."""
    from estimators import initial_leader_belief, make_filter

    f = make_filter(name, dt=cfg.dt, noise=noise, **cfg.filter_params(name, cfg.base_seed))
    T = rec.z.shape[0]
    mean = np.empty((*rec.z.shape[:-1], 5))
    var, nees, var_d = np.empty_like(mean), np.empty(rec.z.shape[:-1]), np.empty(rec.z.shape[:-1])
    xy = slice(X, Y + 1)
    b = initial_leader_belief(f, rec.z[0], rec.seen[0], rec.pose_meas[0])
    spent = 0.0
    for i in range(T):
        if i:
            t0 = time.perf_counter()
            b = f.predict(b)
            if rec.seen[i].any():
                b = f.update(b, rec.z[i], rec.pose_meas[i], mask=rec.seen[i])
            spent += time.perf_counter() - t0
        m, P = b.mean, b.cov
        e = m - rec.leader[i]
        e[..., THETA] = wrap_angle(e[..., THETA])
        mean[i], var[i] = m, np.diagonal(P, axis1=-2, axis2=-1)
        nees[i] = np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])
        los = m[..., xy] - rec.pose[i][..., :2]
        u = los / np.maximum(np.linalg.norm(los, axis=-1, keepdims=True), 1e-9)
        var_d[i] = np.einsum("...i,...ij,...j->...", u, P[..., xy, xy], u)
    us = spent / max(T - 1, 1) / mean[0, ..., 0].size * 1e6
    return FilterRun(mean, var, nees, var_d, us)


def estimation_errors(
    est: NDArray, rec: Recording, *, has_velocity: bool = True
) -> dict[str, NDArray]:
    """Errors of an estimate [x, y, θ, v, ω] (..., 5) against the truth of ``rec``.

    Args:
        est: Estimates, shape (T, W, N, 5); v and ω ignored without ``has_velocity``.
        rec: The recording.
        has_velocity: False for the raw measurement (v, ω errors are NaN).

    Returns:
        ``{metric: (T, W, N)}`` for v, ω, d, β, θ, pos (see the module docstring).
    """
    tru, pf = rec.leader, rec.pose

    def range_bearing(x: NDArray) -> tuple[NDArray, NDArray]:
        dx, dy = x[..., X] - pf[..., 0], x[..., Y] - pf[..., 1]
        return np.hypot(dx, dy), wrap_angle(-x[..., THETA] + np.pi + np.arctan2(dy, dx))  # β_ls

    d_hat, b_hat = range_bearing(est)
    d, b = range_bearing(tru)
    nan = np.full(d.shape, np.nan)
    return {
        "v": est[..., V] - tru[..., V] if has_velocity else nan,
        "w": est[..., OMEGA] - tru[..., OMEGA] if has_velocity else nan,
        "d": d_hat - d,
        "beta": wrap_angle(b_hat - b),
        "theta": wrap_angle(est[..., THETA] - tru[..., THETA]),
        "pos": np.hypot(est[..., X] - tru[..., X], est[..., Y] - tru[..., Y]),
    }


def measurement_errors(rec: Recording) -> dict[str, NDArray]:
    """:func:`estimation_errors` of the raw measurement turned into a leader pose."""
    meas = leader_pose_from_measurement(rec.z, rec.pose_meas)
    state = np.zeros((*meas.shape[:-1], N_ESTIMATED))
    state[..., POSE] = meas
    return estimation_errors(state, rec, has_velocity=False)


def closed_loop(name: str, noise: str, cfg: EstimationConfig, progress: Any = None) -> NDArray:
    """Formation errors of the expert fed by filter ``name`` through the wrapper.

    Args:
        name: Filter name.
        noise: Process-noise preset of the filter.
        cfg: The experiment.
        progress: A tqdm-like bar, or None.

    Returns:
        (e_d, e_β, e_θ), shape (T, W, N, 3) [m, rad, rad].
    """
    from controllers import expert_policy
    from estimators import leader_noise

    env = make_policy_env(
        cfg,
        name,
        leader_info="measured",
        noise=leader_noise(noise),  # the thesis's R even when --sensor-scale changes the sensor
        **cfg.filter_params(name, cfg.base_seed),
    )
    fol = _followers(env)

    def take(obs: NDArray, info: dict[str, NDArray]) -> dict[str, NDArray]:
        return {"err": info["formation_error"][:, fol]}

    return rollout(env, expert_policy(cfg.expert, env), cfg, take, progress)["err"]


def _rms(x: NDArray, cfg: EstimationConfig) -> NDArray:
    """RMS over the profile phase per follower, shape (P, S, N)."""
    return cfg.per_world(rms(cfg.profile_phase(x)))


def _estimation_metrics(
    run: FilterRun, rec: Recording, cfg: EstimationConfig
) -> dict[str, NDArray]:
    """RMS errors, NEES and the filter's own σ per follower, (P, S, N) each.

    ``sd_*``: RMS of √P_ii (``sd_pos``: of √(P_xx + P_yy)) = √mean(P_ii); a consistent
    filter's RMS error equals it.
    """
    m = {k: _rms(v, cfg) for k, v in estimation_errors(run.mean, rec).items()}
    lo, hi = NEES_INTERVAL
    for key, x in (("nees", run.nees), ("nees_in", (run.nees >= lo) & (run.nees <= hi))):
        m[key] = cfg.per_world(cfg.profile_phase(x).mean(axis=0))
    var = run.var
    sd = {"sd_v": var[..., V], "sd_w": var[..., OMEGA], "sd_theta": var[..., THETA]}
    sd["sd_pos"] = var[..., X] + var[..., Y]
    sd["sd_d"] = run.var_d
    m.update({k: _rms(np.sqrt(v), cfg) for k, v in sd.items()})
    return m


def _formation_metrics(err: NDArray, cfg: EstimationConfig) -> dict[str, NDArray]:
    return {
        "e_d": _rms(err[..., 0], cfg),
        "e_beta": np.degrees(_rms(err[..., 1], cfg)),
        "e_theta": np.degrees(_rms(err[..., 2], cfg)),
    }


@dataclass
class FilterBench:
    """Everything :func:`run_experiment` produced.

    Attributes:
        config: The experiment.
        recording: The run every filter reads.
        estimation: Per noise preset, the estimation table: rows the filters (runs:
            :class:`FilterRun`) and :data:`~baselines.estimator_tables.MEAS_ROW`.
        formation: Per noise preset, the closed-loop table: rows
            :data:`~baselines.estimator_tables.TRUTH_ROW` and the filters (runs: their
            formation errors (T, W, N, 3)).
        seconds: Wall time [s].
        batch: Filters per batched call, W·N.
    """

    config: EstimationConfig
    recording: Recording
    estimation: dict[str, Results] = field(default_factory=dict)
    formation: dict[str, Results] = field(default_factory=dict)
    seconds: float = 0.0
    batch: int = 0


def run_experiment(cfg: EstimationConfig, *, progress: bool = True) -> FilterBench:
    """Record, run every filter at every noise preset, and the closed loops."""
    t0 = time.perf_counter()
    n_runs = len(cfg.noises) * len(cfg.filters)
    total = cfg.total_steps * (1 + (n_runs if cfg.formation else 0)) + n_runs
    with progress_bar(total, "Tables 4.1-4.4", progress) as bar:
        bar.set_postfix_str("recording")
        rec = record(cfg, bar)
        bench = FilterBench(cfg, rec, batch=int(rec.seen[0].size))
        meas = {k: _rms(v, cfg) for k, v in measurement_errors(rec).items()}
        truth = _formation_metrics(rec.err, cfg)
        for noise in cfg.noises:
            est = bench.estimation[noise] = Results(cfg)
            form = bench.formation[noise] = Results(cfg)
            form.add(TRUTH_ROW, truth)
            for name in cfg.filters:
                bar.set_postfix_str(f"{name} ({noise}) filter")
                run = run_filter(name, noise, rec, cfg)
                bar.update(1)
                est.add(name, _estimation_metrics(run, rec, cfg), run)
                if cfg.formation:
                    bar.set_postfix_str(f"{name} ({noise}) closed loop")
                    loop = closed_loop(name, noise, cfg, bar)
                    form.add(name, _formation_metrics(loop, cfg), loop)
            est.add(MEAS_ROW, meas)
    bench.seconds = time.perf_counter() - t0
    return bench


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = report.experiment_parser(
        "python -m baselines.estimators",
        "Reproduce the thesis's Tables 4.1-4.4: the leader-state filters (EKF, UKF, CDKF, "
        "SPPF, SRUKF, SRCDKF, CKF, IMM) on five followers in table3_1 at dt = 0.5 s, warm-up "
        "then the leader profiles, at the tuned (judged) and at the thesis's process noise. Prints "
        "Markdown tables (RMS of v, omega, d, beta, theta beside the thesis's, NEES, cost per "
        "filter-step, formation RMS of the hybrid expert fed by each filter) and writes them, "
        "CSVs and PNG plots to --out.",
        EstimationConfig(),
        out=Path("results/estimators"),
        quick="small run for demos and tests: 1 seed, 40 warm-up + 120 profile steps, 10 SPPF "
        "particles (--seeds/--steps/--warmup/--particles still override)",
    )
    parser.add_argument("--particles", type=int, help="particles per SPPF (default: 25)")
    parser.add_argument(
        "--sensor-scale",
        type=float,
        default=1.0,
        help="simulate the leader measurement at this multiple of the thesis's sigma; the "
        "filters keep the thesis's R (ablation; default: 1)",
    )
    parser.add_argument(
        "--motion-noise",
        action="store_true",
        help="keep the env's wheel slip (default: off, the leader drives its profile exactly)",
    )
    report.add_names(parser, "--filters", FILTER_ROWS, "filters to compare")
    report.add_names(parser, "--noises", NOISES, "process-noise presets", metavar="PRESET")
    parser.add_argument(
        "--no-formation",
        action="store_true",
        help="skip the closed loops (hybrid expert fed by each filter)",
    )
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    cfg = report.config_from_args(
        parser,
        args,
        EstimationConfig,
        QUICK,
        filters=tuple(args.filters),
        noises=tuple(args.noises),
        motion_noise=args.motion_noise,
        sensor_scale=args.sensor_scale,
        formation=not args.no_formation,
    )
    bench = run_experiment(cfg, progress=not args.no_progress)
    header = (
        f"## Tables 4.1–4.4 — {len(cfg.filters)} filters × {len(cfg.profiles)} profiles × "
        f"5 followers × {cfg.seeds} seed(s); dt {cfg.dt} s, warm-up {cfg.warmup_steps} steps, "
        f"{cfg.steps} profile steps, wheel slip {'on' if cfg.motion_noise else 'off'}, "
        f"leader measurement σ × {cfg.sensor_scale:g} (filters: the thesis's R), "
        f"SPPF {cfg.particles} particles\n\n"
        "Ours: mean ± std over seeds of the follower-averaged RMS over the profile phase; "
        "ω in rad/s. d, β: range and formation bearing of the estimated leader pose "
        "from the true follower position, minus the true ones; pos: ‖p̂ − p‖. Thesis: Tables "
        "4.1–4.4 (EKF, UKF, CDKF, SPPF; each profile, and the average of its five). NEES: "
        f"mean, and fraction of follower-steps in the χ²₅ 95 % interval; cost: batched over "
        f"{bench.batch} filters. Formation: e_θ = θ^d − θ_ls with θ^d = 0 is mostly geometry "
        "on a turn (a follower 3 m behind on a 6 m radius lags ≈ 28°), and a follower the "
        f"{cfg.expert} expert settles driving in reverse adds ≈ 155° for the whole run: read "
        "e_d and e_β.\n"
    )

    def plots(out: Path) -> list[Path]:
        from baselines.estimator_plots import plot_all

        def errors(est: NDArray | None, rec: Recording) -> dict[str, NDArray]:
            return measurement_errors(rec) if est is None else estimation_errors(est, rec)

        return plot_all(bench, out, errors=errors)

    report.publish(
        args,
        "estimators.md",
        header,
        markdown(bench),
        t0=t0,
        files=lambda out: write_csv(bench, out),
        plots=plots,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
