"""Per-filter cost of filterpy's UKF and EKF vs our batched filters.

One predict + update of the 5-state leader model (Eqs. 4.1–4.2) at dt = 0.5 s.
filterpy runs one filter per object; ours runs B filters per call. Throughput ratio
= (filterpy µs per filter-step) / (ours µs per filter-step); target for the batched
SRUKF over 1024 filters: ≥ 50× filterpy's UKF.

The single-env cases (bare, each wrapper) are measured in interleaved rounds and
reported as medians, so that load from the other core spreads over all of them.

Run: ``python benchmarks/bench_filters.py [--batch 1024] [--steps 200] [--rounds 5]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import estimators
from estimators.models import leader_model


def _data(batch: int, steps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    mdl = leader_model("tuned")
    x = np.tile([3.0, 1.0, 0.4, 0.3, 0.05], (batch, 1)) + rng.normal(0.0, 0.05, (batch, 5))
    fp = np.array([0.0, 0.0, 0.2])
    zs = []
    for _ in range(steps):
        x = mdl.fx(x, 0.5)
        zs.append(mdl.hx(x, fp) + rng.standard_normal((batch, 3)) * np.diag(mdl.R_sqrt))
    return x, fp, np.stack(zs)


def time_filterpy(name: str, steps: int) -> float:
    """µs per predict + update of one filterpy filter."""
    f = estimators.make_filter(name, backend="filterpy")
    _, fp, zs = _data(1, steps)
    b = f.initial_belief(np.array([3.0, 1.0, 0.4, 0.3, 0.05]), np.eye(5) * 0.01)
    t0 = time.perf_counter()
    for k in range(steps):
        b = f.update(f.predict(b), zs[k, 0], fp)
    return (time.perf_counter() - t0) / steps * 1e6


def time_filterpy_plain_ukf(steps: int) -> float:
    """µs per predict + update of a bare filterpy UKF (no angle hooks, fixed Q).

    The cheapest way to run filterpy's UKF on this model: the fair baseline for the
    speed-up (our hooks make the hooked one above slower).
    """
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    mdl = leader_model("tuned")
    _, fp, zs = _data(1, steps)
    ukf = UnscentedKalmanFilter(
        dim_x=5, dim_z=3, dt=0.5, hx=lambda x: mdl.hx(x, fp), fx=mdl.fx,
        points=MerweScaledSigmaPoints(5, alpha=1.0, beta=2.0, kappa=0.0),
    )  # fmt: skip
    ukf.x, ukf.P, ukf.R = np.array([3.0, 1.0, 0.4, 0.3, 0.05]), np.eye(5) * 0.01, mdl.R
    ukf.Q = mdl.Q(ukf.x, 0.5)
    t0 = time.perf_counter()
    for k in range(steps):
        ukf.predict()
        ukf.update(zs[k, 0])
    return (time.perf_counter() - t0) / steps * 1e6


def time_batched(name: str, batch: int, steps: int, **params: Any) -> float:
    """µs per predict + update per filter, for ``batch`` filters in one call."""
    f = estimators.make_filter(name, **params)
    _, fp, zs = _data(batch, steps)
    b = f.initial_belief(np.tile([3.0, 1.0, 0.4, 0.3, 0.05], (batch, 1)), np.eye(5) * 0.01)
    b = f.update(f.predict(b), zs[0], fp)  # warm-up
    t0 = time.perf_counter()
    for k in range(steps):
        b = f.update(f.predict(b), zs[k], fp)
    return (time.perf_counter() - t0) / steps / batch * 1e6


def _env(filt: str | None, **params: object) -> tuple[object, dict[str, np.ndarray]]:
    from formation_env import formation_v1

    env = formation_v1.parallel_env(leader="vc_wc")
    if filt is not None:
        env = estimators.LeaderStateEstimator(env, filt, **params)
    env.reset(seed=0)
    return env, {a: np.zeros(2, np.float32) for a in env.agents}


def time_env(filt: str | None, steps: int, **params: object) -> float:
    """Env-steps/s of one ``formation_v1`` env (5 followers, ``vc_wc``), optionally wrapped."""
    return time_envs({"case": (filt, params)}, steps, rounds=1)["case"][0]


def time_envs(
    cases: dict[str, tuple[str | None, dict[str, object]]], steps: int, rounds: int
) -> dict[str, list[float]]:
    """Env-steps/s of each case, measured in turn ``rounds`` times (interleaved, so a
    busy second core slows every case alike); each measurement is ``steps`` steps after
    a reset and 10 warm-up steps, zero actions."""
    envs = {k: _env(filt, **params) for k, (filt, params) in cases.items()}
    out: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for k, (env, acts) in envs.items():
            env.reset(seed=0)  # type: ignore[attr-defined]
            for _ in range(10):
                env.step(acts)  # type: ignore[attr-defined]
            t0 = time.perf_counter()
            for _ in range(steps):
                env.step(acts)  # type: ignore[attr-defined]
            out[k].append(steps / (time.perf_counter() - t0))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds of the env cases")
    args = p.parse_args()
    fp_plain = time_filterpy_plain_ukf(args.steps)
    fp_ukf = time_filterpy("ukf", args.steps)
    fp_ekf = time_filterpy("ekf", args.steps)
    print("filterpy, one filter, µs per predict + update:")
    print(f"  UKF, bare (no angle hooks, fixed Q)    {fp_plain:8.1f}")
    print(f"  UKF, our angle hooks and Q(x)          {fp_ukf:8.1f}")
    print(f"  EKF, G(x) and Q(x) each step           {fp_ekf:8.1f}")
    print(f"ours, {args.batch} filters per call, µs per filter-step; speed-up vs bare UKF, vs EKF:")
    steps = max(args.steps // 4, 20)
    t_sr = 0.0
    for name in ("ekf", "ukf", "cdkf", "ckf", "srukf", "srcdkf", "imm"):
        t = time_batched(name, args.batch, steps)
        t_sr = t if name == "srukf" else t_sr
        print(f"  {name:7s} {t:8.2f}   {fp_plain / t:7.1f}x   {fp_ekf / t:7.1f}x")
    nb = max(args.batch // 16, 1)
    print(f"  sppf    {time_batched('sppf', nb, 10):8.2f}   (100 particles, {nb} filters)")
    for label, ref in (("bare filterpy UKF", fp_plain), ("hooked filterpy UKF", fp_ukf)):
        ratio = ref / t_sr
        verdict = "meets" if ratio >= 50 else "MISSES"
        print(f"SRUKF x {args.batch} vs {label}: {ratio:.0f}x ({verdict} the >= 50x target)")
    t_np = time_batched("srukf", args.batch, steps, kernel="numpy")
    print(f"  srukf, kernel='numpy' (the numpy path): {t_np:.2f} µs per filter-step, "
          f"{fp_plain / t_np:.0f}x the bare filterpy UKF")  # fmt: skip
    rounds = args.rounds
    print(
        f"single env, 5 followers, env-steps/s, median (min-max) of {rounds} interleaved "
        "rounds of 300 steps (target with the SRUKF wrapper: >= 1000):"
    )
    cases: dict[str, tuple[str | None, dict[str, object]]] = {
        "bare env": (None, {}),
        "srukf (wrapper default)": ("srukf", {}),
        "srukf kernel='numpy'": ("srukf", {"kernel": "numpy"}),
        "srukf posterior='downdate'": ("srukf", {"posterior": "downdate"}),
        "srcdkf": ("srcdkf", {}),
        "ekf": ("ekf", {}),
    }
    res = time_envs(cases, 300, rounds)
    med = {k: float(np.median(v)) for k, v in res.items()}
    for label, v in res.items():
        print(f"  {label:28s} {med[label]:8.0f}   ({min(v):.0f}-{max(v):.0f})")
    default, numpy_path = med["srukf (wrapper default)"], med["srukf kernel='numpy'"]
    verdict = "meets" if default >= 1000 else "MISSES"
    print(
        f"SRUKF wrapper {default:.0f} env-steps/s ({verdict} the >= 1000 target); "
        f"{default / numpy_path:.2f}x the numpy filter path, "
        f"{default / med['bare env']:.2f}x the bare env"
    )


if __name__ == "__main__":
    main()
