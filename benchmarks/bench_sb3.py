"""PPO throughput: the native SB3 VecEnv against the SuperSuit path, in the same run.

Both train the same PPO (same hyperparameters, seed, sub-env count B × 5 followers,
observation transform) for ``--timesteps`` SB3 steps; the only difference is the env:

* native: :func:`formation_env.integrations.sb3.sb3_vec_env` (one batched simulator step for all
  worlds);
* SuperSuit: ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` (B PettingZoo
  envs stepped one after another) through
  :func:`formation_env.integrations.supersuit.supersuit_vec_env`.

Timings interleave the two (native, SuperSuit, native, …) ``--repeats`` times, so load
from other processes hits both alike; the reported figure is the median of each. It
prints PPO steps/s (env + rollout + gradient updates), env-only steps/s, and the ratio.
The target is a PPO ratio ≥ 3×. Single-threaded torch::

    python benchmarks/bench_sb3.py --timesteps 40960 --num-worlds 16 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

import numpy as np


def _env(kind: str, num_worlds: int, features: str) -> Any:
    kw = {"formation": "table3_1", "leader": "vc_wc", "leader_info": "communicated",
          "max_cycles": 500}
    if kind == "native":
        from formation_env.integrations.sb3 import sb3_vec_env

        return sb3_vec_env(num_worlds, features=features, **kw)
    from formation_env.integrations.supersuit import supersuit_vec_env

    return supersuit_vec_env(num_worlds, features=features, **kw)


def ppo_rate(kind: str, num_worlds: int, timesteps: int, features: str, seed: int) -> float:
    """SB3 timesteps per second of a PPO ``learn`` on the given env."""
    from stable_baselines3 import PPO

    venv = _env(kind, num_worlds, features)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=2048, n_epochs=5, seed=seed,
                device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(timesteps)
    rate = model.num_timesteps / (time.perf_counter() - t0)
    venv.close()
    return rate


def env_rate(kind: str, num_worlds: int, steps: int, features: str) -> float:
    """SB3 sub-env steps per second with zero actions (no learning)."""
    venv = _env(kind, num_worlds, features)
    venv.seed(0)
    venv.reset()
    act = np.zeros((venv.num_envs, 2), dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(act)
    rate = steps * venv.num_envs / (time.perf_counter() - t0)
    venv.close()
    return rate


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; prints the table and returns 0."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--timesteps", type=int, default=40_960, help="PPO timesteps per run")
    p.add_argument("--num-worlds", type=int, default=16, help="worlds = SuperSuit copies")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--env-steps", type=int, default=200, help="steps of the env-only timing")
    p.add_argument("--features", default="tracking", choices=["tracking", "raw"])
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    _env("native", 1, args.features).reset()  # compile/load the numba kernels first
    ppo: dict[str, list[float]] = {"native": [], "supersuit": []}
    env: dict[str, list[float]] = {"native": [], "supersuit": []}
    for r in range(args.repeats):
        for kind in ("native", "supersuit"):
            env[kind].append(env_rate(kind, args.num_worlds, args.env_steps, args.features))
            ppo[kind].append(ppo_rate(kind, args.num_worlds, args.timesteps, args.features, r))
    med = {k: {"ppo": statistics.median(ppo[k]), "env": statistics.median(env[k])} for k in ppo}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"PPO throughput, {args.num_worlds} worlds × 5 followers = {args.num_worlds * 5} "
        f"sub-envs, {args.timesteps} timesteps × {args.repeats} repeats (median), "
        f"torch 1 thread, load {load:.2f} on {os.cpu_count()} CPUs\n"
    )
    print("| path | PPO steps/s | env-only steps/s |")
    print("|---|---|---|")
    for k in ("native", "supersuit"):
        print(f"| {k} | {med[k]['ppo']:,.0f} | {med[k]['env']:,.0f} |")
    ratio_ppo = med["native"]["ppo"] / med["supersuit"]["ppo"]
    ratio_env = med["native"]["env"] / med["supersuit"]["env"]
    print(f"\nratio native / SuperSuit: PPO {ratio_ppo:.2f}× (target ≥ 3×), env {ratio_env:.1f}×")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
