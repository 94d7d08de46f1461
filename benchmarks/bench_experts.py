"""Cost of the batched experts against the env step at B = 1024 worlds.

``python benchmarks/bench_experts.py [--num-envs 1024] [--steps 30]`` prints, per expert and
leader-information mode, the mean wall time of ``vector_env.step`` and of
``ExpertPolicy.act_batch`` per call, and their ratio (expert / env). The target:
every expert below 1.0. Both run on the same observations of a ``table3_1`` formation in
the ``open`` map with noise on; the first steps (numba compile, caches) are not timed.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import formation_env
from controllers import EXPERTS, expert_policy


def bench(
    name: str, leader_info: str, num_envs: int, steps: int, warmup: int = 3
) -> tuple[float, float]:
    """Mean seconds per call of (env.step, expert.act_batch)."""
    env = formation_env.vector_env(
        num_envs=num_envs,
        formation="table3_1",
        leader="vd_wd",
        leader_info=leader_info,
        max_cycles=10_000,
    )
    expert = expert_policy(name, env)
    obs, _ = env.reset(seed=0)
    t_env = t_exp = 0.0
    for i in range(warmup + steps):  # bounded
        t0 = time.perf_counter()
        act = expert.act_batch(obs)
        t1 = time.perf_counter()
        obs, *_ = env.step(act)
        t2 = time.perf_counter()
        if i >= warmup:
            t_exp += t1 - t0
            t_env += t2 - t1
    assert np.all(np.isfinite(act))
    return t_env / steps, t_exp / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-envs", type=int, default=1024, help="B (default: %(default)s)")
    p.add_argument("--steps", type=int, default=30, help="timed steps (default: %(default)s)")
    p.add_argument("--experts", nargs="+", default=list(EXPERTS), help="expert names")
    args = p.parse_args()
    B, N = args.num_envs, 5
    print(
        f"B = {B} worlds x {N} followers, {args.steps} timed steps, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )
    print(
        "| expert | leader_info | env step [ms] | expert [ms] | expert/env | "
        "expert follower-steps/s |"
    )
    print("|---|---|---|---|---|---|")
    for leader_info in ("communicated", "measured"):
        for name in args.experts:
            t_env, t_exp = bench(name, leader_info, B, args.steps)
            print(
                f"| {name} | {leader_info} | {1e3 * t_env:.2f} | {1e3 * t_exp:.2f} | "
                f"{t_exp / t_env:.2f} | {B * N / t_exp:,.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
