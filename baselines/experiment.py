"""The experiment every runner of :mod:`baselines` shares: worlds, rollout, results.

One experiment is P leader profiles × S seeds of five followers in ``table3_1`` on the
``open`` map, run as one vector env of W = P·S worlds. World ``w = p·S + k`` (profile p,
seed k) drives the env's warm-up at (v, ω) = (0.3 m/s, 0.05 rad/s), then profile p
(:class:`ProfileSchedule`), and is seeded ``base_seed + w``: every policy run on the same
:class:`ExperimentConfig` sees the same start poses *and* the same noise draws, so the
comparisons are paired (§3.3.3: "the starting poses ... are kept the same through out
all simulations").

* :func:`rollout` steps one batched policy through warm-up + profile and stacks what a
  callback takes from each step; :func:`run_policy` and :func:`run_controller` record
  the truth the Table 3.2 metrics read (:class:`Run`).
* :class:`Results` holds the per-follower metrics of named rows, shape (P, S, N), and
  their :func:`summarize`: follower mean, then mean ± std over seeds (ddof = 0) per
  profile and over the profiles ("avg").
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.thesis import TABLE3_2_PROFILES
from formation_env.tasks import FORMATION_EXPERTS

__all__ = [
    "CONTROLLERS",
    "ExperimentConfig",
    "ProfileSchedule",
    "Results",
    "Run",
    "make_policy_env",
    "progress_bar",
    "rms",
    "rollout",
    "run_controller",
    "run_policy",
    "summarize",
]

#: The experts compared: the thesis's controllers 1–4 in its order, then the two hybrids
#: (the formation experts every formation-keeping task of :mod:`formation_env.tasks` names).
CONTROLLERS: tuple[str, ...] = FORMATION_EXPERTS
#: A summary: ``{profile index as str | "avg": {metric: (mean, std over seeds)}}``.
Summary = dict[str, dict[str, tuple[float, float]]]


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


@dataclass(frozen=True, kw_only=True)
class ExperimentConfig:
    """The worlds of an experiment and the experts run on them (defaults: Table 3.2's).

    Attributes:
        controllers: Expert names (see :data:`controllers.EXPERTS`).
        profiles: Leader profile names after the warm-up.
        seeds: Seeds per profile, S ≥ 1.
        base_seed: Seed of world 0; world w = p·S + k gets ``base_seed + w``.
        warmup_steps: Steps of the constant warm-up (v = 0.3 m/s, ω = 0.05 rad/s).
        steps: Steps of each profile, over which the metrics are taken.
        dt: Control period [s].
        motion_noise: Wheel slip at the env default (False: none).
        sensor_noise: Sensor noise at the env default (False: none).
        sensor_scale: The simulated leader measurement's σ (range, bearing, relative
            orientation) as a multiple of the env default (with ``sensor_noise``).
    """

    controllers: tuple[str, ...] = CONTROLLERS
    profiles: tuple[str, ...] = TABLE3_2_PROFILES
    seeds: int = 3
    base_seed: int = 0
    warmup_steps: int = 400
    steps: int = 600
    dt: float = 0.1  # [s]
    motion_noise: bool = True
    sensor_noise: bool = True
    sensor_scale: float = 1.0

    def __post_init__(self) -> None:
        from controllers import EXPERTS
        from formation_env.profiles import profile_command

        name = type(self).__name__
        bad = [c for c in self.controllers if c not in EXPERTS]
        if bad or not self.controllers:
            raise ValueError(
                f"{name}.controllers must be a non-empty subset of {sorted(EXPERTS)}, "
                f"got {list(self.controllers)!r}"
            )
        if not self.profiles:
            raise ValueError(f"{name}.profiles must not be empty")
        for p in self.profiles:
            try:
                profile_command(p, np.zeros(1))
            except ValueError:
                raise ValueError(
                    f"{name}.profiles must be deterministic profile names "
                    f"(vc_wc, vd_wc, vc_wd, vd_wd, mix, stop), got {p!r}"
                ) from None
        self._check_ints(seeds=1, steps=1, warmup_steps=0)
        if not (isinstance(self.sensor_scale, (int, float)) and self.sensor_scale > 0):
            raise ValueError(f"{name}.sensor_scale must be > 0, got {self.sensor_scale!r}")
        if not (isinstance(self.dt, (int, float)) and self.dt > 0):
            raise ValueError(f"{name}.dt must be > 0 [s], got {self.dt!r}")

    def _check_ints(self, **lows: int) -> None:
        """Raise unless each named field is an int (not a bool) >= its low bound."""
        for key, low in lows.items():
            value = getattr(self, key)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(
                    f"{type(self).__name__}.{key} must be an int >= {low}, got {value!r}"
                )

    @property
    def num_worlds(self) -> int:
        """Worlds W = P·S."""
        return len(self.profiles) * self.seeds

    @property
    def total_steps(self) -> int:
        """Steps per run, warm-up + profile."""
        return self.warmup_steps + self.steps

    @property
    def times(self) -> NDArray:
        """Profile time of each record, shape (total_steps + 1,) [s] (negative: warm-up)."""
        return (np.arange(self.total_steps + 1) - self.warmup_steps) * self.dt

    def profile_phase(self, x: NDArray) -> NDArray:
        """The records after each profile step, ``x[warmup_steps + 1:]`` (time on axis 0)."""
        return x[self.warmup_steps + 1 :]

    def per_world(self, x: NDArray) -> NDArray:
        """Axis W = P·S split into (P, S): shape (W, ...) → (P, S, N)."""
        return x.reshape(len(self.profiles), self.seeds, -1)

    def sections(self) -> list[tuple[str, str]]:
        """Summary keys with their profile names: each profile in order, then ``"avg"``."""
        return [(str(p), name) for p, name in enumerate(self.profiles)] + [("avg", "avg")]

    def env_kwargs(self, leader_info: str = "communicated") -> dict[str, Any]:
        """FormationConfig fields of the experiment's vector env."""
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
            "sensor_noise": self._sensor_noise(),
        }

    def _sensor_noise(self) -> Any:
        if not self.sensor_noise or self.sensor_scale == 1.0:
            return self.sensor_noise
        from formation_env.config import SensorNoise

        base, k = SensorNoise(), float(self.sensor_scale)
        return replace(
            base,
            range_std=k * base.range_std,
            bearing_std=k * base.bearing_std,
            orientation_std=k * base.orientation_std,
        )


def make_policy_env(
    cfg: ExperimentConfig,
    estimator: str | None = None,
    *,
    leader_info: str = "communicated",
    **estimator_options: Any,
) -> Any:
    """The experiment's vector env (``cfg.num_worlds`` worlds), optionally with an estimator.

    Args:
        cfg: The experiment.
        estimator: Filter name of a :class:`estimators.VectorLeaderStateEstimator` around
            the env (its ``leader_estimate`` field), or None.
        leader_info: The env's ``leader_info`` (``"communicated"``, ``"measured"``).
        **estimator_options: Options of the estimator (``noise``, ``n_particles`` …).
    """
    import formation_env

    env: Any = formation_env.vector_env(num_envs=cfg.num_worlds, **cfg.env_kwargs(leader_info))
    if estimator is not None:
        from estimators import VectorLeaderStateEstimator

        env = VectorLeaderStateEstimator(env, filter=estimator, **estimator_options)
    return env


def rollout(
    env: Any,
    policy: Any,
    cfg: ExperimentConfig,
    take: Callable[[NDArray, dict[str, NDArray]], dict[str, NDArray]],
    progress: Any = None,
) -> dict[str, NDArray]:
    """Reset ``env`` at ``cfg.base_seed`` and step ``policy`` through warm-up + profile.

    Args:
        env: A vector env of ``cfg.num_worlds`` worlds (``reset``/``step`` batched).
        policy: ``reset()`` and ``act_batch(obs (W, A, D)) -> (W, A, 2)``.
        cfg: The experiment.
        take: ``take(obs, info) -> {name: array}``, called at reset and after each step.
        progress: A tqdm-like bar (``update(n)``) advanced once per step, or None.

    Returns:
        ``{name: stacked records}``, shape (total_steps + 1, ...) each.

    Raises:
        ValueError: ``env`` has another number of worlds than ``cfg``.
    """
    if env.num_envs != cfg.num_worlds:
        raise ValueError(f"env must have {cfg.num_worlds} worlds (P·S), got {env.num_envs}")
    policy.reset()
    obs, info = env.reset(seed=cfg.base_seed)
    first = take(obs, info)
    out = {
        k: np.empty((cfg.total_steps + 1, *np.shape(v)), np.asarray(v).dtype)
        for k, v in first.items()
    }
    for k, v in first.items():
        out[k][0] = v
    for i in range(1, cfg.total_steps + 1):  # bounded: warm-up + profile steps
        obs, _, _, _, info = env.step(policy.act_batch(obs))
        if info["done"].any():  # max_cycles = total + 1, so never; guard the invariant
            raise RuntimeError(f"world reset inside the run at step {i}")
        for k, v in take(obs, info).items():
            out[k][i] = v
        if progress is not None:
            progress.update(1)
    return out


@dataclass
class Run:
    """Recorded truth of one policy in all its worlds (W = P·S), T = warm-up + steps + 1.

    Attributes:
        controller: Row label (expert name or model).
        time: Profile time of each record, shape (T,) [s] (negative in the warm-up).
        leader: Leader [x, y, θ, v, ω], shape (T, W, 5).
        pose: Follower poses [x, y, θ], shape (T, W, N, 3).
        vel: Follower applied [v, ω], shape (T, W, N, 2).
        err: Follower (e_d, e_β, e_θ) at the origin, shape (T, W, N, 3) [m, rad, rad].
        slots: Desired (d^d, β^d, θ^d), shape (N, 3).
        offset: The static controller's offset o [m], or None for the other policies.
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


def _truth(obs: NDArray, info: dict[str, NDArray]) -> dict[str, NDArray]:
    return {
        "leader": info["leader_state"][:, 0],  # every follower's leader is robot 0
        "pose": info["pose"],
        "vel": info["velocity"],
        "err": info["formation_error"],
    }


def run_policy(
    name: str,
    policy: Any,
    cfg: ExperimentConfig,
    env: Any | None = None,
    progress: Any = None,
    *,
    offset: float | None = None,
) -> Run:
    """Run any batched policy on every (profile, seed) world of ``cfg`` (:func:`rollout`).

    Args:
        name: Row label.
        policy: ``act_batch(obs (B, A, D), done=None) -> (B, A, 2)`` and ``reset()``.
        cfg: The experiment.
        env: The vector env (default :func:`make_policy_env`); its worlds must be
            ``cfg.num_worlds``.
        progress: A tqdm-like bar advanced once per step, or None.
        offset: The policy's offset point o [m] (static_fl), kept in the :class:`Run`.

    Raises:
        ValueError: ``env`` has another number of worlds than ``cfg``.
    """
    t0 = time.perf_counter()
    env = make_policy_env(cfg) if env is None else env
    rec = rollout(env, policy, cfg, _truth, progress)
    return Run(
        controller=name,
        time=cfg.times,
        slots=np.asarray(env.config.slots, dtype=float),
        offset=offset,
        seconds=time.perf_counter() - t0,
        **rec,
    )


def run_controller(name: str, cfg: ExperimentConfig, progress: Any = None) -> Run:
    """Run expert ``name`` on every (profile, seed) world of ``cfg`` in one vector env."""
    from controllers import expert_policy

    env = make_policy_env(cfg)
    expert = expert_policy(name, env)
    offset = float(expert.controller.gains.offset) if name == "static_fl" else None
    return run_policy(name, expert, cfg, env, progress, offset=offset)


def rms(x: NDArray) -> NDArray:
    """Root mean square over axis 0 (time)."""
    return np.sqrt(np.mean(np.square(x), axis=0))


def summarize(
    per_follower: Mapping[str, NDArray],
    combine: Mapping[str, Callable[[dict[str, NDArray]], NDArray]] | None = None,
) -> Summary:
    """Follower-averaged metrics, mean ± std over seeds, per profile index and ``"avg"``.

    Args:
        per_follower: ``{metric: (P, S, N)}``.
        combine: Extra metrics made from the follower means ``{metric: (P, S)}``.

    Returns:
        ``{profile_index_or_"avg": {metric: (mean, std)}}`` with profile indices as str.
    """
    avg = {k: v.mean(axis=-1) for k, v in per_follower.items()}  # (P, S)
    for key, fn in (combine or {}).items():
        avg[key] = fn(avg)
    P = next(iter(avg.values())).shape[0]
    out: Summary = {}
    for p in range(P):
        out[str(p)] = {k: (float(v[p].mean()), float(v[p].std())) for k, v in avg.items()}
    out["avg"] = {
        k: (float(v.mean(axis=0).mean()), float(v.mean(axis=0).std())) for k, v in avg.items()
    }
    return out


@dataclass
class Results:
    """Named rows of one experiment: per-follower metrics, summaries and recordings.

    Attributes:
        config: The experiment.
        per_follower: ``{row: {metric: (P, S, N)}}``.
        summary: ``{row: {profile index | "avg": {metric: (mean, std)}}}``.
        runs: What each recorded row ran (a :class:`Run`, a filter run …), by row.
        seconds: Wall time [s].
        learned: Rows that are learned policies (the others are experts or filters).
        combine: Extra summary metrics made from the follower means (:func:`summarize`).
    """

    config: ExperimentConfig
    per_follower: dict[str, dict[str, NDArray]] = field(default_factory=dict)
    summary: dict[str, Summary] = field(default_factory=dict)
    runs: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    learned: tuple[str, ...] = ()
    combine: Mapping[str, Callable[[dict[str, NDArray]], NDArray]] = field(default_factory=dict)

    def add(self, row: str, per_follower: dict[str, NDArray], run: Any = None) -> None:
        """Add a row: its metrics ``{metric: (P, S, N)}``, their summary and its run."""
        self.per_follower[row] = per_follower
        self.summary[row] = summarize(per_follower, self.combine)
        if run is not None:
            self.runs[row] = run


@contextmanager
def progress_bar(total: int, desc: str, enabled: bool) -> Iterator[Any]:
    """A tqdm bar on stderr (``update``, ``set_postfix_str``); hidden unless ``enabled``."""
    from tqdm import tqdm

    with tqdm(
        total=total, desc=desc, unit="step", disable=not enabled, mininterval=0.5, file=sys.stderr
    ) as bar:
        yield bar
