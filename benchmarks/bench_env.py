"""Env throughput: formation_env single and batched, against MPE2 and VMAS in the same run.

    python benchmarks/bench_env.py                # full (about 3 minutes)
    python benchmarks/bench_env.py --quick        # fewer steps, no VMAS at 1024 envs
    python benchmarks/bench_env.py --leader route # the office rows with one leader only

Targets, 1 leader + 5 followers with 16 sonars each:
single env on ``open`` ≥ 5× MPE2 ``simple_spread_v4`` (6 agents); ``vector_env`` at
B = 1024 ≥ 10× VMAS ``navigation`` (6 agents, 12-ray lidar, CPU) at 1024 envs;
``office`` within 3× of ``open``; the office driven by the DES expert (B = 128) with
its DES leader ≥ 0.6× the same with ``leader="route"``, and the ``des`` expert's
``act_batch`` ≤ 3× ``blended_hybrid``'s on the same observations (``--driven-envs``).
MPE2 and VMAS are measured when the ``bench`` extra is installed. Figures are
env-steps/s (one step of one world with all its agents).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

import formation_env

#: The open map runs its default profile leader. The office runs with its waypoint
#: route (a scripted leader: the simulator's own cost) and with its default DES leader,
#: which plans and steps per world in Python (controllers/navigation): the navigation
#: layer's cost on top.
OPEN_LEADER = "vc_wc"
OFFICE_LEADERS = ("route", "des")


def rate(step: Callable[[], None], steps: int, per_step: int = 1, warmup: int = 5) -> float:
    """Env-steps per second of ``step`` (which advances ``per_step`` worlds)."""
    for _ in range(warmup):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * per_step / (time.perf_counter() - t0)


def single(scenario: str, formation: str, steps: int, leader: str) -> float:
    env = formation_env.parallel_env(
        scenario=scenario,
        formation=formation,
        n_followers=5,
        max_cycles=10**6,
        leader=leader,
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = [{a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents} for _ in range(64)]
    k = iter(range(10**9))

    def step() -> None:
        _, _, term, trunc, _ = env.step(acts[next(k) % 64])
        if term["follower_0"] or trunc["follower_0"]:  # team arrival or the time limit
            env.reset()

    return rate(step, steps)


def batched(scenario: str, formation: str, num_envs: int, steps: int, leader: str) -> float:
    venv = formation_env.vector_env(
        num_envs, scenario=scenario, formation=formation, n_followers=5, leader=leader
    )
    venv.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (num_envs, venv.num_agents, 2))
    return rate(lambda: venv.step(acts), steps, num_envs)


def driven(leader: str, num_envs: int, steps: int, warmup: int = 50) -> tuple[float, float, float]:
    """The office with the DES expert driving its followers, as a user runs it.

    Random actions leave the followers jittering at the start, where the DES leader's
    team layer (lanes, queues, ways round walls) costs least; driven, the team spreads
    along the route and queues at doors. Times ``vector_env.step`` and, on the same
    observations, the ``des`` and ``blended_hybrid`` experts' ``act_batch`` over
    ``steps`` steps after ``warmup``.

    Returns:
        ``(env-steps/s, des act_batch [ms], blended_hybrid act_batch [ms])``.
    """
    from controllers import expert_policy

    venv = formation_env.vector_env(
        num_envs, scenario="office", formation="wedge", n_followers=5, leader=leader
    )
    obs, _ = venv.reset(seed=0)
    des, hybrid = expert_policy("des", venv), expert_policy("blended_hybrid", venv)
    t_env = t_des = t_hyb = 0.0
    for i in range(warmup + steps):  # bounded
        t0 = time.perf_counter()
        act = des.act_batch(obs)
        t1 = time.perf_counter()
        hybrid.act_batch(obs)
        t2 = time.perf_counter()
        obs, *_ = venv.step(act)
        t3 = time.perf_counter()
        if i >= warmup:
            t_des, t_hyb, t_env = t_des + t1 - t0, t_hyb + t2 - t1, t_env + t3 - t2
    return steps * num_envs / t_env, 1e3 * t_des / steps, 1e3 * t_hyb / steps


def mpe2(steps: int) -> float | None:
    try:
        from mpe2 import simple_spread_v4
    except ImportError:
        return None
    env = simple_spread_v4.parallel_env(N=6, max_cycles=10**6)
    env.reset(seed=0)
    acts = {a: env.action_space(a).sample() for a in env.agents}
    return rate(lambda: env.step(acts), steps)


def vmas(num_envs: int, steps: int) -> float | None:
    try:
        import torch
        import vmas
    except ImportError:
        return None
    torch.set_num_threads(2)
    env = vmas.make_env(
        "navigation",
        num_envs=num_envs,
        device="cpu",
        n_agents=6,
        continuous_actions=True,
        max_steps=None,
        seed=0,
    )
    env.reset()
    acts = [torch.zeros((num_envs, 2)) for _ in range(6)]
    return rate(lambda: env.step(acts), steps, num_envs, warmup=3)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="formation_env throughput vs MPE2 and VMAS")
    parser.add_argument("--quick", action="store_true", help="fewer steps, skip VMAS at 1024")
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument(
        "--driven-envs",
        type=int,
        default=128,
        help="worlds of the office rows driven by the DES expert (0: skip them)",
    )
    parser.add_argument(
        "--leader",
        nargs="+",
        default=list(OFFICE_LEADERS),
        help="leader(s) of the office rows, one pair of rows each (default: route des): "
        "route (its waypoints), des (the map's default: planner + DES) or any "
        "FormationConfig.leader name",
    )
    args = parser.parse_args(argv)
    n1, nb = (500, 10) if args.quick else (4000, 60)
    B = args.num_envs

    fig: dict[str, float | None] = {}
    office = {lead: f"formation office (leader={lead})" for lead in args.leader}
    fig["formation open, single"] = single("open", "table3_1", n1, OPEN_LEADER)
    for lead, name in office.items():
        fig[f"{name}, single"] = single("office", "wedge", n1, lead)
    fig[f"formation open, B={B}"] = batched("open", "table3_1", B, nb, OPEN_LEADER)
    for lead, name in office.items():
        fig[f"{name}, B={B}"] = batched("office", "wedge", B, nb, lead)
    D, cost = args.driven_envs, {}
    for lead, name in office.items() if D else ():
        fig[f"{name}, B={D}, driven by expert:des"], *cost[lead] = driven(lead, D, nb * 2)
    fig["MPE2 simple_spread_v4 (6 agents), single"] = mpe2(n1)
    fig["VMAS navigation (6 agents), 1 env"] = vmas(1, max(n1 // 10, 50))
    fig[f"VMAS navigation (6 agents), {B} envs"] = None if args.quick else vmas(B, 20)

    print("| env | env-steps/s |")
    print("|---|---|")
    for name, value in fig.items():
        print(f"| {name} | {'not installed / skipped' if value is None else f'{value:,.0f}'} |")

    def ratio(a: str, b: str, target: float, better: str = "higher") -> None:
        x, y = fig[a], fig[b]
        if x is None or y is None:
            return
        r = x / y
        ok = r >= target if better == "higher" else r <= target
        print(
            f"- {a} / {b} = {r:.1f}x (target {'>=' if better == 'higher' else '<='} "
            f"{target:g}x: {'met' if ok else 'NOT met'})"
        )

    print()
    ratio("formation open, single", "MPE2 simple_spread_v4 (6 agents), single", 5)
    ratio(f"formation open, B={B}", f"VMAS navigation (6 agents), {B} envs", 10)
    ratio("formation open, single", "VMAS navigation (6 agents), 1 env", 5)
    for name in office.values():
        ratio(f"formation open, B={B}", f"{name}, B={B}", 3, better="lower")
        ratio("formation open, single", f"{name}, single", 3, better="lower")
    if "route" in office and "des" in office and D:
        ratio(
            f"{office['des']}, B={D}, driven by expert:des",
            f"{office['route']}, B={D}, driven by expert:des",
            0.6,
        )
    for lead, (t_des, t_hyb) in cost.items():
        print(
            f"- office (leader={lead}), B={D}, driven: act_batch des {t_des:.2f} ms, "
            f"blended_hybrid {t_hyb:.2f} ms = {t_des / t_hyb:.1f}x (target <= 3x: "
            f"{'met' if t_des <= 3 * t_hyb else 'NOT met'})"
        )


if __name__ == "__main__":
    main()
