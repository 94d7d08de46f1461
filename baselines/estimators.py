"""Tables 4.1–4.4 of the thesis: the leader-state filters compared (SPEC §7–8, issue 4).

``python -m baselines.estimators`` runs every filter of :data:`estimators.FILTERS` on
the leader profiles at dt = 0.5 s, once with the thesis's process noise and once with
the tuned defaults, and writes Markdown tables beside the thesis's numbers, CSVs and
PNG plots like Figs. 4.1–4.4.

The experiment (choices the thesis leaves open are marked *ours*):

* Five followers in ``table3_1`` on the ``open`` map, dt = 0.5 s, the thesis's
  measurement noise (σ 0.1 m, 5°, 5°; env default ``sensor_noise``), the followers'
  own poses measured with σ 0.02 m, 1° (env default). *Ours*: no wheel slip
  (``motion_noise=False``) so that the leader drives its profile exactly, as the
  thesis's simulated leader did; ``--motion-noise`` puts the env's slip back (it is a
  random walk on the leader's pose that Eq. 4.1's noise does not model).
* A warm-up of 80 steps (40 s) at (v, ω) = (0.3 m/s, 0.05 rad/s), then each profile
  for 480 steps (240 s, one full cycle of ``mix``). World ``w = p·S + k`` (profile p,
  seed k) is seeded ``base_seed + w``: every filter sees the same worlds.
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
  formation bearing ``β = −θ_l + π + atan2(y_l − y_f, x_l − x_f)`` (SPEC §3) of the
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
  ``leader_estimate`` field; RMS of e_d [m], e_β [°], e_θ [°]. The ``communicated
  truth`` row is the recording run itself (true leader state, no filter).
* **Goal check** (issue 4), per noise preset: every cell (profile or average × v, ω,
  d, β, θ) of the best of our sigma-point filters (UKF, CDKF, SRUKF, SRCDKF, CKF) over
  the best of the thesis's EKF, UKF and CDKF in that cell, and the cells won; the IMM on
  ``vd_wd``. **Ranking**: the thesis's order of EKF, UKF, CDKF, SPPF by average RMS
  beside ours (ties within 1 %). Our profiles are the project's (SPEC §8; the thesis's
  are lost), so a cell compares like-named profiles, not the same trajectories.
* **Predicted σ** (one filter, :data:`SIGMA_TABLE_FILTER`): the RMS over the profile
  phase of the filter's √P_ii for v, ω, θ and √(P_xx + P_yy) for the position, beside its
  RMS error. A consistent filter has RMS ≈ σ (NEES ≈ 5), so where it is consistent σ is
  the accuracy the stated noise allows that filter: the yardstick for the thesis's
  smallest numbers (e.g. ``vc_wc`` θ 5.7e-3 rad from 5° measurements).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FILTER_ROWS",
    "NOISES",
    "PROFILES",
    "THESIS_COLUMNS",
    "THESIS_TABLES",
    "ExperimentConfig",
    "Recording",
    "Results",
    "closed_loop",
    "estimation_errors",
    "main",
    "markdown",
    "record",
    "run_experiment",
    "run_filter",
]

#: Filters in the thesis's order (Tables 4.1–4.4), then the project's extra ones.
FILTER_ROWS: tuple[str, ...] = ("ekf", "ukf", "cdkf", "sppf", "srukf", "srcdkf", "ckf", "imm")
#: Leader profiles (SPEC §8).
PROFILES: tuple[str, ...] = ("vc_wc", "vd_wc", "vc_wd", "vd_wd", "mix")
#: Process-noise presets of :data:`estimators.NOISE_PRESETS`: thesis, then tuned.
NOISES: tuple[str, ...] = ("thesis", "tuned")
MEAS_ROW = "measurement"
TRUTH_ROW = "communicated truth"
#: Estimation metrics: key, header, digits.
EST_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("v", "v [m/s]", 4),
    ("w", "ω [rad/s]", 5),
    ("d", "d [m]", 4),
    ("beta", "β [rad]", 4),
    ("theta", "θ [rad]", 4),
    ("pos", "pos [m]", 4),
)
EST_METRICS: tuple[str, ...] = tuple(c[0] for c in EST_COLUMNS)
#: The filter's own σ beside its error (RMS over the profile phase of √P_ii; ``sd_pos``
#: of √(P_xx + P_yy)): key, the error metric it predicts.
SIGMA_METRICS: tuple[tuple[str, str], ...] = (
    ("sd_v", "v"),
    ("sd_w", "w"),
    ("sd_theta", "theta"),
    ("sd_pos", "pos"),
)
FORM_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("e_d", "e_d [m]", 4),
    ("e_beta", "e_β [°]", 3),
    ("e_theta", "e_θ [°]", 3),
)
FORM_METRICS: tuple[str, ...] = tuple(c[0] for c in FORM_COLUMNS)
#: χ²₅ 95 % interval of the NEES of a consistent filter (n = 5).
NEES_INTERVAL: tuple[float, float] = (0.8312116, 12.832502)
#: Column order of the thesis's Tables 4.1–4.4: v^cω^c, v^dω^c, v^cω^d, v^dω^d, Mix,
#: Average_error (our profile names, then "avg").
THESIS_COLUMNS: tuple[str, ...] = (*PROFILES, "avg")
#: Tables 4.1 (EKF), 4.2 (UKF), 4.3 (CDKF) and 4.4 (SPPF) as printed: rows v [m/s],
#: ω [rad/s], d [m], β [rad], θ [rad]; columns :data:`THESIS_COLUMNS`. Each printed
#: average is the mean of its five profiles to < 0.4 % (the EKF's are rounded further).
_THESIS_PRINTED: dict[str, tuple[tuple[float, ...], ...]] = {
    "ekf": (  # Table 4.1
        (9.1e-3, 0.0136, 0.0333, 0.0604, 0.0399, 0.0313),
        (5.136e-4, 2.0036e-4, 4e-3, 6.2e-3, 4.6e-3, 3.1e-3),
        (0.0330, 0.0355, 0.1098, 0.1789, 0.1246, 0.0964),
        (0.0170, 0.0177, 0.1899, 0.3069, 0.2161, 0.15),
        (6.3e-3, 4.7e-3, 0.1466, 0.2170, 0.1586, 0.107),
    ),
    "ukf": (  # Table 4.2
        (8.9e-3, 0.014, 0.0336, 0.0603, 3.92e-2, 0.0312),
        (2.0474e-4, 3.6084e-4, 3.9e-3, 6.1e-3, 4.41e-3, 2.995e-3),
        (0.0344, 0.031, 0.105, 0.1629, 1.235e-1, 0.09136),
        (0.0171, 0.0173, 0.179, 0.3086, 0.2142, 0.14724),
        (5.7e-3, 4.5e-3, 0.144, 0.2160, 0.1581, 0.10566),
    ),
    "cdkf": (  # Table 4.3
        (8.6e-3, 0.014, 0.0337, 0.0604, 3.99e-2, 0.03132),
        (2.1714e-4, 3.9e-4, 3.9e-3, 6.1e-3, 4.6e-3, 3.041e-3),
        (0.0317, 0.0339, 0.1115, 0.1729, 1.247e-1, 0.09494),
        (0.0148, 0.0163, 0.186, 0.3088, 0.2185, 0.14888),
        (6.1e-3, 3.9e-3, 0.1475, 0.2179, 0.1586, 0.1068),
    ),
    "sppf": (  # Table 4.4
        (0.0106, 0.0148, 0.05, 0.0673, 0.0662, 0.04178),
        (4.0076e-4, 8.4007e-4, 4.2e-3, 6.4e-3, 5.2e-3, 3.4081e-3),
        (0.0336, 0.0394, 0.1709, 0.167, 0.1853, 0.11924),
        (0.0175, 0.0185, 0.3092, 0.31, 0.3217, 0.19538),
        (6.7e-3, 7.8e-3, 0.1985, 0.22, 0.2434, 0.13528),
    ),
}
#: The same by column: ``THESIS_TABLES[profile | "avg"][filter] = (v, ω, d, β, θ)`` RMS.
THESIS_TABLES: dict[str, dict[str, tuple[float, float, float, float, float]]] = {
    col: {
        f: (rows[0][j], rows[1][j], rows[2][j], rows[3][j], rows[4][j])
        for f, rows in _THESIS_PRINTED.items()
    }
    for j, col in enumerate(THESIS_COLUMNS)
}
#: Initial σ of [v, ω, x, y, θ] (as the estimator wrappers start).
_INIT_STD = np.array([0.3, 0.2, 0.3, 0.3, 0.2])
_LOST_STD = 10.0  # [m], initial σ of x, y when the leader is not seen at reset


@dataclass(frozen=True, kw_only=True)
class ExperimentConfig:
    """What :func:`run_experiment` runs.

    Attributes:
        filters: Filter names (see :data:`estimators.FILTERS`).
        profiles: Leader profile names after the warm-up.
        noises: Process-noise presets (``"thesis"``, ``"tuned"``).
        seeds: Seeds per profile, S ≥ 1.
        base_seed: Seed of world 0; world w = p·S + k gets ``base_seed + w``.
        warmup_steps: Steps of the constant warm-up (v = 0.3 m/s, ω = 0.05 rad/s).
        steps: Steps of each profile, over which the metrics are taken.
        dt: Sampling and control period [s] (thesis: 0.5).
        motion_noise: Wheel slip at the env default (False: none, the thesis's leader).
        particles: Particles per SPPF.
        sensor_scale: The simulated leader measurement's σ (range, bearing, relative
            orientation) as a multiple of the thesis's; the filters keep the thesis's R.
            Below 1 it asks what the thesis's sensor must have been (an ablation).
        formation: Also run the closed loops (hybrid expert fed by each filter).
    """

    filters: tuple[str, ...] = FILTER_ROWS
    profiles: tuple[str, ...] = PROFILES
    noises: tuple[str, ...] = NOISES
    seeds: int = 5
    base_seed: int = 0
    warmup_steps: int = 80
    steps: int = 480
    dt: float = 0.5  # [s]
    motion_noise: bool = False
    particles: int = 25
    sensor_scale: float = 1.0
    formation: bool = True

    def __post_init__(self) -> None:
        from estimators import FILTERS, NOISE_PRESETS
        from formation_env.profiles import profile_command

        bad = [f for f in self.filters if f not in FILTERS]
        if bad or not self.filters:
            raise ValueError(
                f"ExperimentConfig.filters must be a non-empty subset of {list(FILTERS)}, "
                f"got {list(self.filters)!r}"
            )
        bad = [n for n in self.noises if n not in NOISE_PRESETS]
        if bad or not self.noises:
            raise ValueError(
                f"ExperimentConfig.noises must be a non-empty subset of {sorted(NOISE_PRESETS)}, "
                f"got {list(self.noises)!r}"
            )
        if not self.profiles:
            raise ValueError("ExperimentConfig.profiles must not be empty")
        for p in self.profiles:
            try:
                profile_command(p, np.zeros(1))
            except ValueError:
                raise ValueError(
                    "ExperimentConfig.profiles must be deterministic profile names "
                    f"(vc_wc, vd_wc, vc_wd, vd_wd, mix, stop), got {p!r}"
                ) from None
        for name, low in (("seeds", 1), ("steps", 1), ("warmup_steps", 0), ("particles", 2)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"ExperimentConfig.{name} must be an int >= {low}, got {value!r}")
        if not (isinstance(self.sensor_scale, (int, float)) and self.sensor_scale > 0):
            raise ValueError(
                f"ExperimentConfig.sensor_scale must be > 0, got {self.sensor_scale!r}"
            )
        if not (isinstance(self.dt, (int, float)) and self.dt > 0):
            raise ValueError(f"ExperimentConfig.dt must be > 0 [s], got {self.dt!r}")

    @property
    def num_worlds(self) -> int:
        """Worlds W = P·S."""
        return len(self.profiles) * self.seeds

    @property
    def total_steps(self) -> int:
        """Steps per run, warm-up + profile."""
        return self.warmup_steps + self.steps

    def env_kwargs(self, leader_info: str) -> dict[str, Any]:
        """FormationConfig fields of a vector env of this experiment."""
        from baselines.controllers import ProfileSchedule

        return {
            "scenario": "open",
            "formation": "table3_1",
            "n_followers": 5,
            "leader": ProfileSchedule(self.profiles, self.seeds),
            "leader_info": leader_info,
            "dt": self.dt,
            "warmup_steps": self.warmup_steps,
            "max_cycles": self.total_steps + 1,  # no auto-reset inside a run
            "motion_noise": self.motion_noise,
            "sensor_noise": True if self.sensor_scale == 1.0 else self._scaled_sensor(),
        }

    def _scaled_sensor(self) -> Any:
        from formation_env.config import SensorNoise

        base, k = SensorNoise(), float(self.sensor_scale)
        return replace(
            base,
            range_std=k * base.range_std,
            bearing_std=k * base.bearing_std,
            orientation_std=k * base.orientation_std,
        )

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
        leader: True leader state [v, ω, x, y, θ] (filter order), shape (T, W, N, 5).
        err: Formation errors (e_d, e_β, e_θ) of the hybrid on the true leader state,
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


def record(cfg: ExperimentConfig, progress: Any = None) -> Recording:
    """Drive the followers with the hybrid expert on the communicated truth; record all.

    Args:
        cfg: The experiment.
        progress: A tqdm-like bar (``update(n)``), or None.
    """
    import formation_env
    from controllers import expert_policy

    t0 = time.perf_counter()
    env = formation_env.vector_env(num_envs=cfg.num_worlds, **cfg.env_kwargs("communicated"))
    expert = expert_policy("hybrid", env)
    expert.reset()
    L, fol = env.obs_layout, _followers(env)
    T = cfg.total_steps + 1
    W, N = cfg.num_worlds, len(fol)
    z, pm, pose, err = (np.empty((T, W, N, 3)) for _ in range(4))
    seen = np.empty((T, W, N), dtype=bool)
    leader = np.empty((T, W, N, 5))

    def put(i: int, obs: NDArray, info: dict[str, NDArray]) -> None:
        rows = obs[:, fol].astype(float)
        z[i] = rows[..., L["leader_measurement"]]
        seen[i] = rows[..., L["leader_visible"]][..., 0] > 0.5
        pm[i] = rows[..., L["pose"]]
        pose[i] = info["pose"][:, fol]
        leader[i] = info["leader_state"][:, fol][..., [3, 4, 0, 1, 2]]  # → v, ω, x, y, θ
        err[i] = info["formation_error"][:, fol]

    obs, info = env.reset(seed=cfg.base_seed)
    put(0, obs, info)
    for i in range(1, T):  # bounded: warm-up + profile steps
        obs, _, _, _, info = env.step(expert.act_batch(obs))
        if info["done"].any():
            raise RuntimeError(f"world reset inside the run at step {i}")
        put(i, obs, info)
        if progress is not None:
            progress.update(1)
    return Recording(
        time=(np.arange(T) - cfg.warmup_steps) * cfg.dt,
        z=z,
        seen=seen,
        pose_meas=pm,
        pose=pose,
        leader=leader,
        err=err,
        seconds=time.perf_counter() - t0,
    )


def _measured_pose(z: NDArray, pose_meas: NDArray) -> NDArray:
    """Leader [x, y, θ] from a measurement and the measured own pose, shape (..., 3)."""
    from formation_env.kinematics import wrap_angle

    ang = pose_meas[..., 2] + z[..., 1]
    return np.stack(
        [
            pose_meas[..., 0] + z[..., 0] * np.cos(ang),
            pose_meas[..., 1] + z[..., 0] * np.sin(ang),
            wrap_angle(pose_meas[..., 2] + z[..., 2]),
        ],
        -1,
    )


def initial_belief(f: Any, z: NDArray, seen: NDArray, pose_meas: NDArray) -> Any:
    """Start beliefs (..., 5) from a first measurement, as the estimator wrappers do."""
    p = _measured_pose(z, pose_meas)
    mean = np.zeros((*z.shape[:-1], 5))
    mean[..., 2:] = np.where(seen[..., None], p, pose_meas)
    sd = np.broadcast_to(_INIT_STD, mean.shape).copy()
    sd[..., 2:4] = np.where(seen[..., None], sd[..., 2:4], _LOST_STD)
    return f.initial_belief(mean, sd[..., :, None] * np.eye(5) * sd[..., None, :])


@dataclass
class FilterRun:
    """One filter over a recording.

    Attributes:
        mean: Posterior means [v, ω, x, y, θ], shape (T, W, N, 5).
        var: Posterior variances, shape (T, W, N, 5).
        nees: NEES per record, shape (T, W, N).
        us_per_step: Wall time of predict + update per filter-step [µs].
    """

    mean: NDArray
    var: NDArray
    nees: NDArray
    us_per_step: float


def run_filter(name: str, noise: str, rec: Recording, cfg: ExperimentConfig) -> FilterRun:
    """Run filter ``name`` at process noise ``noise`` batched over every follower of ``rec``."""
    from estimators import NOISE_PRESETS, make_filter

    f = make_filter(
        name, dt=cfg.dt, noise=NOISE_PRESETS[noise], **cfg.filter_params(name, cfg.base_seed)
    )
    T = rec.z.shape[0]
    mean = np.empty((*rec.z.shape[:-1], 5))
    var, nees = np.empty_like(mean), np.empty(rec.z.shape[:-1])
    b = initial_belief(f, rec.z[0], rec.seen[0], rec.pose_meas[0])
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
        e[..., 4] = (e[..., 4] + np.pi) % (2.0 * np.pi) - np.pi
        mean[i], var[i] = m, np.diagonal(P, axis1=-2, axis2=-1)
        nees[i] = np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])
    return FilterRun(mean, var, nees, spent / max(T - 1, 1) / mean[0, ..., 0].size * 1e6)


def estimation_errors(
    est: NDArray, rec: Recording, *, has_velocity: bool = True
) -> dict[str, NDArray]:
    """Errors of an estimate [v, ω, x, y, θ] (..., 5) against the truth of ``rec``.

    Args:
        est: Estimates, shape (T, W, N, 5); v and ω ignored without ``has_velocity``.
        rec: The recording.
        has_velocity: False for the raw measurement (v, ω errors are NaN).

    Returns:
        ``{metric: (T, W, N)}`` for v, ω, d, β, θ, pos (see the module docstring).
    """
    from formation_env.kinematics import wrap_angle

    tru, pf = rec.leader, rec.pose

    def range_bearing(x: NDArray) -> tuple[NDArray, NDArray]:
        dx, dy = x[..., 2] - pf[..., 0], x[..., 3] - pf[..., 1]
        return np.hypot(dx, dy), wrap_angle(-x[..., 4] + np.pi + np.arctan2(dy, dx))  # SPEC §3

    d_hat, b_hat = range_bearing(est)
    d, b = range_bearing(tru)
    nan = np.full(d.shape, np.nan)
    return {
        "v": est[..., 0] - tru[..., 0] if has_velocity else nan,
        "w": est[..., 1] - tru[..., 1] if has_velocity else nan,
        "d": d_hat - d,
        "beta": wrap_angle(b_hat - b),
        "theta": wrap_angle(est[..., 4] - tru[..., 4]),
        "pos": np.hypot(est[..., 2] - tru[..., 2], est[..., 3] - tru[..., 3]),
    }


def _rms(x: NDArray, cfg: ExperimentConfig) -> NDArray:
    """RMS over the profile phase per follower, shape (P, S, N)."""
    win = x[cfg.warmup_steps + 1 :]
    r = np.sqrt(np.mean(np.square(win), axis=0))
    return r.reshape(len(cfg.profiles), cfg.seeds, -1)


def _sigma_metrics(var: NDArray, cfg: ExperimentConfig) -> dict[str, NDArray]:
    """The filter's predicted σ (see :data:`SIGMA_METRICS`) per follower, (P, S, N) each.

    ``_rms(√P_ii) = √mean(P_ii)``: a consistent filter's RMS error equals it.
    """
    sd = {"sd_v": var[..., 0], "sd_w": var[..., 1], "sd_theta": var[..., 4]}
    sd["sd_pos"] = var[..., 2] + var[..., 3]
    return {k: _rms(np.sqrt(v), cfg) for k, v in sd.items()}


def _profile_mean(x: NDArray, cfg: ExperimentConfig) -> NDArray:
    win = x[cfg.warmup_steps + 1 :]
    return win.mean(axis=0).reshape(len(cfg.profiles), cfg.seeds, -1)


def closed_loop(name: str, noise: str, cfg: ExperimentConfig, progress: Any = None) -> NDArray:
    """Formation errors of the hybrid expert fed by filter ``name`` through the wrapper.

    Args:
        name: Filter name.
        noise: Process-noise preset of the filter.
        cfg: The experiment.
        progress: A tqdm-like bar, or None.

    Returns:
        (e_d, e_β, e_θ), shape (T, W, N, 3) [m, rad, rad].
    """
    import formation_env
    from controllers import expert_policy
    from estimators import NOISE_PRESETS, VectorLeaderStateEstimator

    env = VectorLeaderStateEstimator(
        formation_env.vector_env(num_envs=cfg.num_worlds, **cfg.env_kwargs("measured")),
        filter=name,
        noise=NOISE_PRESETS[noise],  # the thesis's R even when --sensor-scale changes the sensor
        **cfg.filter_params(name, cfg.base_seed),
    )
    expert = expert_policy("hybrid", env)
    expert.reset()
    fol = _followers(env)
    err = np.empty((cfg.total_steps + 1, cfg.num_worlds, len(fol), 3))
    obs, info = env.reset(seed=cfg.base_seed)
    err[0] = info["formation_error"][:, fol]
    for i in range(1, cfg.total_steps + 1):  # bounded
        obs, _, _, _, info = env.step(expert.act_batch(obs))
        if info["done"].any():
            raise RuntimeError(f"world reset inside the run at step {i}")
        err[i] = info["formation_error"][:, fol]
        if progress is not None:
            progress.update(1)
    return err


def _summarize(per: dict[str, NDArray]) -> dict[str, dict[str, tuple[float, float]]]:
    """(P, S, N) arrays → follower mean → ``{profile index | "avg": {metric: (mean, std)}}``."""
    avg = {k: v.mean(axis=-1) for k, v in per.items()}  # (P, S)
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
    """Everything :func:`run_experiment` produced.

    ``est[noise][row]`` and ``form[noise][row]``: per-follower metrics (P, S, N);
    ``*_summary``: the same summarized (see :func:`_summarize`); ``cost[noise][row]``:
    µs per filter-step; ``runs[noise][row]``: the :class:`FilterRun`; ``loops[noise][row]``:
    closed-loop formation errors (T, W, N, 3).
    """

    config: ExperimentConfig
    recording: Recording
    est: dict[str, dict[str, dict[str, NDArray]]] = field(default_factory=dict)
    est_summary: dict[str, dict[str, dict[str, dict[str, tuple[float, float]]]]] = field(
        default_factory=dict
    )
    form: dict[str, dict[str, dict[str, NDArray]]] = field(default_factory=dict)
    form_summary: dict[str, dict[str, dict[str, dict[str, tuple[float, float]]]]] = field(
        default_factory=dict
    )
    cost: dict[str, dict[str, float]] = field(default_factory=dict)
    runs: dict[str, dict[str, FilterRun]] = field(default_factory=dict)
    loops: dict[str, dict[str, NDArray]] = field(default_factory=dict)
    seconds: float = 0.0
    batch: int = 0


def _form_metrics(err: NDArray, cfg: ExperimentConfig) -> dict[str, NDArray]:
    return {
        "e_d": _rms(err[..., 0], cfg),
        "e_beta": np.degrees(_rms(err[..., 1], cfg)),
        "e_theta": np.degrees(_rms(err[..., 2], cfg)),
    }


def run_experiment(cfg: ExperimentConfig, *, progress: bool = True) -> Results:
    """Record, run every filter at every noise preset, and the closed loops."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    n_runs = len(cfg.noises) * len(cfg.filters)
    total = cfg.total_steps * (1 + (n_runs if cfg.formation else 0)) + n_runs
    with tqdm(
        total=total,
        desc="Tables 4.1-4.4",
        unit="step",
        disable=not progress,
        mininterval=0.5,
        file=sys.stderr,
    ) as bar:
        bar.set_postfix_str("recording")
        rec = record(cfg, bar)
        res = Results(cfg, rec, batch=int(rec.seen[0].size))
        meas = _measured_pose(rec.z, rec.pose_meas)
        meas_state = np.concatenate([np.zeros((*meas.shape[:-1], 2)), meas], -1)
        meas_err = estimation_errors(meas_state, rec, has_velocity=False)
        truth_form = _form_metrics(rec.err, cfg)
        for noise in cfg.noises:
            est: dict[str, dict[str, NDArray]] = {}
            form: dict[str, dict[str, NDArray]] = {TRUTH_ROW: truth_form}
            res.cost[noise], res.runs[noise], res.loops[noise] = {}, {}, {}
            for name in cfg.filters:
                bar.set_postfix_str(f"{name} ({noise}) filter")
                run = run_filter(name, noise, rec, cfg)
                bar.update(1)
                e = estimation_errors(run.mean, rec)
                m = {k: _rms(v, cfg) for k, v in e.items()}
                m["nees"] = _profile_mean(run.nees, cfg)
                lo, hi = NEES_INTERVAL
                m["nees_in"] = _profile_mean((run.nees >= lo) & (run.nees <= hi), cfg)
                m.update(_sigma_metrics(run.var, cfg))
                est[name] = m
                res.cost[noise][name] = run.us_per_step
                res.runs[noise][name] = run
                if cfg.formation:
                    bar.set_postfix_str(f"{name} ({noise}) closed loop")
                    loop = closed_loop(name, noise, cfg, bar)
                    res.loops[noise][name] = loop
                    form[name] = _form_metrics(loop, cfg)
            est[MEAS_ROW] = {k: _rms(v, cfg) for k, v in meas_err.items()}
            res.est[noise] = est
            res.form[noise] = form
            res.est_summary[noise] = {r: _summarize(m) for r, m in est.items()}
            res.form_summary[noise] = {r: _summarize(m) for r, m in form.items()}
    res.seconds = time.perf_counter() - t0
    return res


# ---------------------------------------------------------------------- output
def _cell(ms: tuple[float, float], digits: int, seeds: int, *, sci: bool = False) -> str:
    mean, std = ms
    if not np.isfinite(mean):
        return "–"
    fmt = f".{max(digits - 2, 1)}e" if sci else f".{digits}f"
    return f"{mean:{fmt}}" if seeds == 1 else f"{mean:{fmt}} ± {std:{fmt}}"


def _thesis(tkey: str, row: str, cfg: ExperimentConfig) -> list[str]:
    """The thesis's (v, ω, d, β, θ) of ``row`` in column ``tkey`` as table cells."""
    vals = THESIS_TABLES.get(tkey, {}).get(row)
    if vals is None or (tkey == "avg" and tuple(cfg.profiles) != PROFILES):
        return ["–"] * 5  # the thesis's average is over its five profiles only
    return [f"{v:.2e}" if i == 1 else f"{v:.4g}" for i, v in enumerate(vals)]


def _sections(cfg: ExperimentConfig) -> list[tuple[str, str, str]]:
    return [("avg", "avg", "average of profiles " + ", ".join(cfg.profiles))] + [
        (str(p), name, f"profile {name}") for p, name in enumerate(cfg.profiles)
    ]


#: Sigma-point filters of the goal check (issue 4: "our sigma-point filters").
SIGMA_POINT: tuple[str, ...] = ("ukf", "cdkf", "srukf", "srcdkf", "ckf")
#: Thesis filters whose best cell the goal check compares with (Tables 4.1–4.3).
THESIS_KALMAN: tuple[str, ...] = ("ekf", "ukf", "cdkf")
#: Filters of the thesis's ranking (Tables 4.1–4.4).
RANKED: tuple[str, ...] = ("ekf", "ukf", "cdkf", "sppf")
#: Relative difference under which two average RMS count as a tie in the ranking.
RANK_TIE = 0.01
_GOAL_COLS: tuple[str, ...] = ("v", "w", "d", "beta", "theta")
_GOAL_HEAD: tuple[str, ...] = ("v", "ω", "d", "β", "θ")


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _table(head: Sequence[str]) -> list[str]:
    return [_row(head), "|" + "---|" * len(head)]


def _goal_keys(cfg: ExperimentConfig) -> list[tuple[str, str]]:
    """(summary key, thesis column) of each profile the thesis has, then the average."""
    keys = [(str(p), name) for p, name in enumerate(cfg.profiles) if name in THESIS_TABLES]
    if tuple(cfg.profiles) == PROFILES:  # the average is comparable only over all five
        keys.append(("avg", "avg"))
    return keys


def goal_check(res: Results, noise: str) -> list[str]:
    """Markdown lines: the issue's goal cell by cell, and the IMM on ``vd_wd``.

    Every cell (profile or average × v, ω, d, β, θ): the best of our sigma-point
    filters (:data:`SIGMA_POINT`) divided by the best of the thesis's EKF, UKF and CDKF
    (Tables 4.1–4.3) in that cell; ≤ 1 (bold) matches or beats it. The won cells are
    counted per row and in all. The IMM on ``vd_wd`` is compared with both.
    """
    cfg = res.config
    est = res.est_summary[noise]
    sp = [f for f in SIGMA_POINT if f in est]
    keys = _goal_keys(cfg)
    if not sp or not keys:
        return []
    out = [
        f"#### Goal check, `{noise}`: best of our sigma-point filters ({', '.join(sp)}) / "
        "best of the thesis's EKF, UKF, CDKF, cell by cell (≤ 1, bold: matches or beats)",
        "",
        *_table(("profile", *_GOAL_HEAD, "cells won")),
    ]
    won = total = 0
    for key, tkey in keys:
        thesis = np.min([THESIS_TABLES[tkey][f] for f in THESIS_KALMAN], axis=0)
        ours = np.array([min(est[f][key][c][0] for f in sp) for c in _GOAL_COLS])
        ratio = ours / thesis
        cells = [f"**{r:.2f}**" if r <= 1.0 else f"{r:.2f}" for r in ratio]
        n_won = int(np.sum(ratio <= 1.0))
        won, total = won + n_won, total + len(ratio)
        out.append(_row((tkey, *cells, f"{n_won}/{len(ratio)}")))
    out.append(_row(("**all cells**", *[""] * len(_GOAL_COLS), f"**{won}/{total}**")))
    if "imm" in est and "vd_wd" in cfg.profiles:
        key = str(cfg.profiles.index("vd_wd"))
        imm = np.array([est["imm"][key][c][0] for c in _GOAL_COLS])
        best = np.array([min(est[f][key][c][0] for f in sp) for c in _GOAL_COLS])
        thesis = np.min([THESIS_TABLES["vd_wd"][f] for f in THESIS_KALMAN], axis=0)
        for label, ref in (("best sigma-point", best), ("best thesis", thesis)):
            ratio = imm / ref
            cells = [f"**{r:.2f}**" if r <= 1.0 else f"{r:.2f}" for r in ratio]
            n_won = int(np.sum(ratio <= 1.0))
            out.append(_row((f"vd_wd: IMM / {label}", *cells, f"{n_won}/{len(ratio)}")))
    out.append("")
    return out


def _order(values: dict[str, float]) -> str:
    """``"UKF < CDKF ≈ EKF < SPPF"``: ascending, ≈ between neighbours within :data:`RANK_TIE`."""
    names = sorted(values, key=values.__getitem__)
    text = names[0].upper()
    for prev, name in itertools.pairwise(names):
        tie = values[name] <= values[prev] * (1.0 + RANK_TIE)
        text += (" ≈ " if tie else " < ") + name.upper()
    return text


def _compatible(a: dict[str, float], b: dict[str, float]) -> bool:
    """No pair strictly ordered one way in ``a`` and the other way in ``b`` (ties agree)."""

    def less(v: dict[str, float], x: str, y: str) -> bool:
        return v[y] > v[x] * (1.0 + RANK_TIE)

    return not any(less(a, x, y) and less(b, y, x) for x in a for y in a if x != y)


def ranking(res: Results, noise: str) -> list[str]:
    """Markdown lines: the thesis's order of EKF, UKF, CDKF, SPPF by average RMS vs ours.

    One row per metric; neighbours within :data:`RANK_TIE` are ties (≈). "compatible":
    no pair of filters ordered one way by the thesis and the other way by us.
    """
    cfg = res.config
    est = res.est_summary[noise]
    ranked = [f for f in RANKED if f in est]
    if len(ranked) < 2 or tuple(cfg.profiles) != PROFILES:
        return []
    out = [
        f"#### Ranking, `{noise}`: {', '.join(f.upper() for f in ranked)} by average RMS over "
        f"the five profiles (≈: within {RANK_TIE:.0%})",
        "",
        *_table(("metric", "thesis (Tables 4.1–4.4)", "ours", "compatible")),
    ]
    for j, (col, head) in enumerate(zip(_GOAL_COLS, _GOAL_HEAD)):
        theirs = {f: THESIS_TABLES["avg"][f][j] for f in ranked}
        ours = {f: est[f]["avg"][col][0] for f in ranked}
        ok = "yes" if _compatible(theirs, ours) else "no"
        out.append(_row((head, _order(theirs), _order(ours), ok)))
    out.append("")
    return out


#: Filter of the σ table (one is enough: the Gaussian filters nearly coincide).
SIGMA_TABLE_FILTER = "ukf"


def sigma_table(res: Results, noise: str) -> list[str]:
    """Markdown lines: a filter's own σ beside its RMS error, per profile, and the thesis's UKF.

    σ is the RMS over the profile phase of √P_ii (position: √(P_xx + P_yy)); a
    consistent filter has RMS ≈ σ. Where the filter is consistent, σ is what it can
    reach under this noise, to set beside the thesis's numbers.
    """
    cfg = res.config
    est = res.est_summary[noise]
    name = SIGMA_TABLE_FILTER
    if name not in est:
        return []
    head = ["profile", "NEES"]
    for _, label in (("v", "v"), ("w", "ω"), ("theta", "θ"), ("pos", "pos")):
        head += [f"{label} RMS", f"{label} σ"]
    head += ["thesis UKF v", "thesis UKF ω", "thesis UKF θ"]
    out = [
        f"#### Predicted σ vs RMS error, `{noise}`, {name} (consistent: RMS ≈ σ, NEES ≈ 5; "
        "v [m/s], ω [rad/s], θ [rad], pos [m])",
        "",
        *_table(head),
    ]
    for key, tkey, _ in _sections(cfg)[1:] + _sections(cfg)[:1]:
        s = est[name][key]
        cells = [tkey, f"{s['nees'][0]:.1f}"]
        for sd, err in SIGMA_METRICS:
            fmt = ".2e" if err == "w" else ".4f"
            cells += [f"{s[err][0]:{fmt}}", f"{s[sd][0]:{fmt}}"]
        th = _thesis(tkey, "ukf", cfg)
        cells += [th[0], th[1], th[4]]
        out.append(_row(cells))
    out.append("")
    return out


def markdown(res: Results) -> str:
    """All tables as Markdown: per noise preset, estimation then formation, per profile."""
    cfg = res.config
    S = cfg.seeds
    lines: list[str] = []
    for noise in cfg.noises:
        est, form = res.est_summary[noise], res.form_summary[noise]
        rows = [r for r in (*cfg.filters, MEAS_ROW) if r in est]
        lines += [f"### Estimation RMS, process noise `{noise}`", ""]
        head = [
            "filter",
            *(h for _, h, _ in EST_COLUMNS),
            "thesis v",
            "thesis ω",
            "thesis d",
            "thesis β",
            "thesis θ",
            "NEES",
            "NEES in 95 %",
            "µs/filter-step",
        ]
        for key, tkey, title in _sections(cfg):
            lines += [f"#### {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for row in rows:
                s = est[row][key]
                ours = [_cell(s[k], d, S, sci=(k == "w")) for k, _, d in EST_COLUMNS]
                if row == MEAS_ROW:
                    extra = ["–", "–", "–"]
                else:
                    extra = [
                        _cell(s["nees"], 2, S),
                        _cell(s["nees_in"], 2, S),
                        f"{res.cost[noise][row]:.1f}",
                    ]
                lines.append(_row([row, *ours, *_thesis(tkey, row, cfg), *extra]))
            lines.append("")
        lines += goal_check(res, noise)
        lines += ranking(res, noise)
        lines += sigma_table(res, noise)
        if cfg.formation:
            lines += [f"### Formation RMS of the hybrid expert fed by each filter, `{noise}`", ""]
            fhead = ["filter"]
            for _, tkey, _ in _sections(cfg):
                fhead += [f"{tkey} {h}" for _, h, _ in FORM_COLUMNS]
            lines += ["| " + " | ".join(fhead) + " |", "|" + "---|" * len(fhead)]
            for row in form:
                cells = [row]
                for key, _, _ in _sections(cfg):
                    cells += [_cell(form[row][key][k], d, S) for k, _, d in FORM_COLUMNS]
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def write_csv(res: Results, out: Path) -> list[Path]:
    """Write the summaries (estimation, formation) and the per-follower rows."""
    cfg = res.config
    paths = [out / "estimators.csv", out / "estimators_formation.csv", out / "estimators_raw.csv"]
    keys = (*EST_METRICS, "nees", "nees_in", *(k for k, _ in SIGMA_METRICS))
    with paths[0].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "noise",
                "filter",
                "profile",
                "seeds",
                *(f"{k}_{s}" for k in keys for s in ("mean", "std")),
                "us_per_filter_step",
                *(f"thesis_{k}" for k in ("v", "w", "d", "beta", "theta")),
            ]
        )
        for noise, by_row in res.est_summary.items():
            for row, by_key in by_row.items():
                for key, tkey, _ in _sections(cfg):
                    s = by_key[key]
                    vals = [f"{v:.6g}" for k in keys for v in s.get(k, (np.nan, np.nan))]
                    thesis = THESIS_TABLES.get(tkey, {}).get(row, ("",) * 5)
                    cost = res.cost[noise].get(row, "")
                    cost_s = f"{cost:.3g}" if cost != "" else ""
                    w.writerow([noise, row, tkey, cfg.seeds, *vals, cost_s, *thesis])
    with paths[1].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "noise",
                "filter",
                "profile",
                "seeds",
                *(f"{k}_{s}" for k in FORM_METRICS for s in ("mean", "std")),
            ]
        )
        for noise, by_row in res.form_summary.items():
            for row, by_key in by_row.items():
                for key, tkey, _ in _sections(cfg):
                    s = by_key[key]
                    w.writerow(
                        [
                            noise,
                            row,
                            tkey,
                            cfg.seeds,
                            *(f"{v:.6g}" for k in FORM_METRICS for v in s[k]),
                        ]
                    )
    with paths[2].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["noise", "filter", "profile", "seed", "follower", *keys, *FORM_METRICS])
        for noise in cfg.noises:
            for row, m in res.est[noise].items():
                fm = res.form[noise].get(row)
                P, S, N = m["d"].shape
                for p in range(P):
                    for k in range(S):
                        for f in range(N):
                            ev = [f"{m[key][p, k, f]:.6g}" if key in m else "" for key in keys]
                            fv = [f"{fm[key][p, k, f]:.6g}" if fm else "" for key in FORM_METRICS]
                            w.writerow(
                                [
                                    noise,
                                    row,
                                    cfg.profiles[p],
                                    cfg.base_seed + p * S + k,
                                    f,
                                    *ev,
                                    *fv,
                                ]
                            )
    return paths


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m baselines.estimators",
        description=(
            "Reproduce the thesis's Tables 4.1-4.4: the leader-state filters (EKF, UKF, "
            "CDKF, SPPF, SRUKF, SRCDKF, CKF, IMM) on five followers in table3_1 at dt = 0.5 s, "
            "warm-up then the leader profiles, at the thesis's and at the tuned process noise. "
            "Prints Markdown tables (RMS of v, omega, d, beta, theta beside the thesis's, NEES, "
            "cost per filter-step, formation RMS of the hybrid expert fed by each filter) and "
            "writes them, CSVs and PNG plots to --out."
        ),
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("results/estimators"),
        help="output directory (default: %(default)s)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small run for demos and tests: 1 seed, 40 warm-up + 120 profile steps, "
        "10 SPPF particles (--seeds/--steps/--warmup/--particles still override)",
    )
    p.add_argument("--seeds", type=int, default=None, help="seeds per profile (default: 5)")
    p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="steps of each profile after the warm-up (default: 480 = 240 s at dt 0.5)",
    )
    p.add_argument(
        "--warmup",
        type=int,
        default=None,
        help="warm-up steps at v=0.3 m/s, omega=0.05 rad/s (default: 80 = 40 s)",
    )
    p.add_argument("--particles", type=int, default=None, help="particles per SPPF (default: 25)")
    p.add_argument(
        "--base-seed",
        type=int,
        default=0,
        help="seed of world 0; world p*S+k gets base+p*S+k (default: %(default)s)",
    )
    p.add_argument(
        "--sensor-scale",
        type=float,
        default=1.0,
        help="simulate the leader measurement at this multiple of the thesis's sigma; the "
        "filters keep the thesis's R (ablation; default: 1)",
    )
    p.add_argument(
        "--motion-noise",
        action="store_true",
        help="keep the env's wheel slip (default: off, the leader drives its profile exactly)",
    )
    p.add_argument(
        "--filters",
        nargs="+",
        default=list(FILTER_ROWS),
        metavar="NAME",
        help=f"filters to compare (default: {' '.join(FILTER_ROWS)})",
    )
    p.add_argument(
        "--profiles",
        nargs="+",
        default=list(PROFILES),
        metavar="NAME",
        help=f"leader profiles after the warm-up (default: {' '.join(PROFILES)})",
    )
    p.add_argument(
        "--noises",
        nargs="+",
        default=list(NOISES),
        metavar="PRESET",
        help=f"process-noise presets (default: {' '.join(NOISES)})",
    )
    p.add_argument(
        "--no-formation",
        action="store_true",
        help="skip the closed loops (hybrid expert fed by each filter)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    quick = {"seeds": 1, "steps": 120, "warmup_steps": 40, "particles": 10} if args.quick else {}
    chosen = {
        "seeds": args.seeds,
        "steps": args.steps,
        "warmup_steps": args.warmup,
        "particles": args.particles,
    }
    overrides = {**quick, **{k: v for k, v in chosen.items() if v is not None}}
    t0 = time.perf_counter()
    try:
        cfg = ExperimentConfig(
            filters=tuple(args.filters),
            profiles=tuple(args.profiles),
            noises=tuple(args.noises),
            base_seed=args.base_seed,
            motion_noise=args.motion_noise,
            sensor_scale=args.sensor_scale,
            formation=not args.no_formation,
            **overrides,
        )
    except ValueError as exc:
        parser.error(str(exc))
    res = run_experiment(cfg, progress=not args.no_progress)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    tables = markdown(res)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    header = (
        f"## Tables 4.1–4.4 — {len(cfg.filters)} filters × {len(cfg.profiles)} profiles × "
        f"5 followers × {cfg.seeds} seed(s); dt {cfg.dt} s, warm-up {cfg.warmup_steps} steps, "
        f"{cfg.steps} profile steps, wheel slip {'on' if cfg.motion_noise else 'off'}, "
        f"leader measurement σ × {cfg.sensor_scale:g} (filters: the thesis's R), "
        f"SPPF {cfg.particles} particles\n\n"
        "Ours: mean ± std over seeds of the follower-averaged RMS over the profile phase; "
        "ω in rad/s. d, β: range and formation bearing (SPEC §3) of the estimated leader pose "
        "from the true follower position, minus the true ones; pos: ‖p̂ − p‖. Thesis: Tables "
        "4.1–4.4 (EKF, UKF, CDKF, SPPF; each profile, and the average of its five). NEES: "
        f"mean, and fraction of follower-steps in the χ²₅ 95 % interval; cost: batched over "
        f"{res.batch} filters. Formation: e_θ = θ^d − θ_ls with θ^d = 0 is mostly geometry on "
        "a turn (a follower 3 m behind on a 6 m radius lags ≈ 28°), and a follower the hybrid "
        "expert settles driving in reverse adds ≈ 155° for the whole run: read e_d and e_β.\n"
    )
    (out / "estimators.md").write_text(header + "\n" + tables)
    paths = write_csv(res, out)
    t_sim = time.perf_counter() - t0
    pngs: list[Path] = []
    if not args.no_plots:
        from baselines.estimator_plots import plot_all

        pngs = plot_all(res, out)
    elapsed = time.perf_counter() - t0
    print(header)
    print(tables)
    print(
        "wrote "
        + ", ".join(str(p) for p in (*paths, out / "estimators.md"))
        + (f" and {len(pngs)} PNGs" if pngs else "")
    )
    print(
        f"elapsed {elapsed:.1f} s (runs + metrics {t_sim:.1f} s, plots {elapsed - t_sim:.1f} s; "
        f"1-min load average {load:.2f} on {os.cpu_count()} CPUs)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
