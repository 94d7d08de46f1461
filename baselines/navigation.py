"""Chapter 5 runner: DES leader and followers through the ``office`` map (SPEC §8).

For each formation (``line``, ``wedge``, ``diamond``, ``triangle``; 4 followers as in
Fig. 5.12) it runs ``--seeds`` worlds in one batched simulator (world b has seed
``--base-seed`` + b), the
leader ``leader="des"`` and the followers ``expert_policy("des", env)``, until every
leader reaches the goal or ``--max-steps``. Per seed: goal reached, time, collisions
(contact onsets of the leader and of the followers), minimum clearance (robot body to
wall / circle, and between robots), formation RMS over the steps a follower spends in
pure formation keeping (O1F2), and DES transitions per minute (leader; followers'
mean). Writes ``navigation.csv`` (per seed), ``navigation.md`` (table), the figures
``nav_paths.png`` (Fig. 5.3/5.9), ``nav_errors.png`` (Fig. 5.11), ``nav_des.png``
(Fig. 5.12) and ``nav_run.gif``.

Run ``python -m baselines.navigation`` (``--quick``: 4 seeds, two formations).
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FORMATIONS", "RunResult", "main", "run_formation"]

FORMATIONS = ("line", "wedge", "diamond", "triangle")


@dataclass
class RunResult:
    """Per-seed metrics of one formation, and world 0's traces for the figures."""

    formation: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    path: NDArray | None = None  # (T, R, 2)
    errors: NDArray | None = None  # (T, N, 3)
    leader_states: list[str] = field(default_factory=list)
    follower_states: list[list[str]] = field(default_factory=list)
    waypoints: NDArray | None = None
    circles: NDArray | None = None


def _pair_min_distance(pose: NDArray) -> NDArray:
    """Smallest distance between two robots of each world, shape (B,)."""
    p = pose[:, :, :2]
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
    d[:, np.arange(p.shape[1]), np.arange(p.shape[1])] = np.inf
    return d.min(axis=(1, 2))


def run_formation(
    formation: str,
    seeds: int,
    n_followers: int,
    max_steps: int,
    progress: Any = None,
    base_seed: int = 0,
    form: str = "static",
) -> RunResult:
    """Run one formation over ``seeds`` worlds; see the module docstring for the metrics."""
    from controllers.navigation.follower import des_expert
    from controllers.planner import clearance, world_walls
    from formation_env.vector import FormationVectorEnv

    env = FormationVectorEnv(
        seeds,
        scenario="office",
        leader="des",
        formation=formation,
        n_followers=n_followers,
        max_cycles=max_steps,
    )
    sim = env.sim
    leader = sim.driver.policy
    expert = des_expert(env, form=form)
    obs, _ = env.reset(seed=base_seed)
    expert.reset()
    B, N, dt, r = seeds, n_followers, env.config.dt, env.config.robot.radius
    walls = world_walls(sim.world)
    live = np.ones(B, bool)
    t_end = np.full(B, max_steps * dt)
    reached = np.zeros(B, bool)
    coll = np.zeros((B, N + 1), np.int64)
    clr_static = np.full(B, np.inf)
    clr_robot = np.full(B, np.inf)
    sq = np.zeros((B, N, 3))
    cnt = np.zeros((B, N))
    res = RunResult(formation)
    path, errs = [sim.pose[0, :, :2].copy()], [sim.formation_error()[0].copy()]
    res.leader_states.append(leader.des.state[0])
    res.follower_states.append(expert.states(0))
    res.waypoints, res.circles = leader.waypoints[0].copy(), sim.circles[0].copy()
    for k in range(max_steps):  # bounded by --max-steps
        act = expert.act_batch(obs)
        out = sim.step(act)
        obs = out.obs
        c = clearance(sim.pose[:, :, :2].reshape(-1, 2), walls, np.zeros((0, 3)))
        c = c.reshape(B, N + 1)
        circ = np.linalg.norm(sim.pose[:, :, None, :2] - sim.circles[:, None, :, :2], axis=-1)
        circ = (circ - sim.circles[:, None, :, 2]).min(-1) if sim.circles.shape[1] else c
        body = np.minimum(c, circ).min(1) - r
        clr_static[live] = np.minimum(clr_static[live], body[live])
        clr_robot[live] = np.minimum(clr_robot[live], _pair_min_distance(sim.pose)[live] - 2 * r)
        coll[live] = sim.collisions[live]
        err = sim.formation_error()
        pure = (
            np.array([[expert.des.state[b * N + j] == "O1F2" for j in range(N)] for b in range(B)])
            & live[:, None]
        )
        sq += np.where(pure[..., None], err**2, 0.0)
        cnt += pure
        if live[0]:
            path.append(sim.pose[0, :, :2].copy())
            errs.append(err[0].copy())
            res.leader_states.append(leader.des.state[0])
            res.follower_states.append(expert.states(0))
        ended = live & (out.terminated | out.truncated)
        t_end[ended] = (k + 1) * dt
        reached |= live & out.terminated
        live &= ~ended
        if progress is not None:
            progress.update(1)
        if not live.any():
            break
    rms = np.sqrt(sq / np.maximum(cnt, 1)[..., None])
    for b in range(B):
        minutes = t_end[b] / 60.0
        lt = sum(1 for t in leader.des.log if t.unit == b and t.time <= t_end[b])
        ft = sum(1 for t in expert.des.log if t.unit // N == b and t.time <= t_end[b])
        res.rows.append(
            {
                "formation": formation,
                "seed": base_seed + b,
                "goal_reached": bool(reached[b]),
                "time_s": round(float(t_end[b]), 1),
                "leader_collisions": int(coll[b, 0]),
                "follower_collisions": int(coll[b, 1:].sum()),
                "min_clearance_static_m": round(float(clr_static[b]), 3),
                "min_clearance_robots_m": round(float(clr_robot[b]), 3),
                "rms_e_d_m": round(float(rms[b, :, 0].mean()), 4),
                "rms_e_beta_deg": round(float(np.degrees(rms[b, :, 1]).mean()), 3),
                "rms_e_theta_deg": round(float(np.degrees(rms[b, :, 2]).mean()), 3),
                "pure_formation_share": round(float(cnt[b].sum() / max(N * t_end[b] / dt, 1)), 3),
                "leader_transitions_per_min": round(lt / minutes, 2),
                "follower_transitions_per_min": round(ft / N / minutes, 2),
            }
        )
    res.path, res.errors = np.array(path), np.array(errs)
    return res


def summary_table(results: list[RunResult]) -> str:
    """Markdown table, one row per formation."""
    head = (
        "| formation | goal reached | time [s] | leader 0-collision seeds | follower 0-collision "
        "seeds | follower collisions (mean) | min clearance static [m] | min clearance robots "
        "[m] | RMS e_d [m] | RMS e_β [°] | RMS e_θ [°] | pure formation share | leader DES "
        "trans./min | follower DES trans./min |"
    )
    lines = [head, "|" + "---|" * 14]
    for res in results:
        rows = res.rows
        n = len(rows)
        a = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        lines.append(
            f"| {res.formation} | {int(a['goal_reached'].sum())}/{n} | {a['time_s'].mean():.1f} "
            f"| {int((a['leader_collisions'] == 0).sum())}/{n} "
            f"| {int((a['follower_collisions'] == 0).sum())}/{n} "
            f"| {a['follower_collisions'].mean():.2f} | {a['min_clearance_static_m'].min():.3f} "
            f"| {a['min_clearance_robots_m'].min():.3f} | {a['rms_e_d_m'].mean():.3f} "
            f"| {a['rms_e_beta_deg'].mean():.2f} | {a['rms_e_theta_deg'].mean():.2f} "
            f"| {a['pure_formation_share'].mean():.2f} "
            f"| {a['leader_transitions_per_min'].mean():.2f} "
            f"| {a['follower_transitions_per_min'].mean():.2f} |"
        )
    return "\n".join(lines)


def _draw_map(ax: Any, walls: NDArray, circles: NDArray) -> None:
    from matplotlib.patches import Circle

    for x1, y1, x2, y2 in walls:
        ax.plot([x1, x2], [y1, y2], "k-", lw=1.5)
    for cx, cy, cr in circles:
        ax.add_patch(Circle((cx, cy), cr, color="0.3"))
    ax.set_aspect("equal")


_ORDER = {s: i for i, s in enumerate(("O1G1", "O1G2", "O2G1", "O2G2", "O3G1", "O3G2"))}
_FORDER = {s: i for i, s in enumerate(("O1F1", "O1F2", "O2F1", "O2F2", "O3F1", "O3F2"))}


def plot_results(results: list[RunResult], out: pathlib.Path, dt: float) -> list[pathlib.Path]:
    """Fig. 5.3/5.9 paths, Fig. 5.11 error traces, Fig. 5.12 DES states (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controllers.planner import world_walls
    from formation_env.world import load_map

    walls = world_walls(load_map("office"))
    files = []
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    for ax, res in zip(axes.ravel(), results):
        assert res.path is not None and res.waypoints is not None and res.circles is not None
        _draw_map(ax, walls, res.circles)
        wp = res.waypoints
        ax.plot(wp[:, 0], wp[:, 1], "gs", ms=6, label="waypoints")
        ax.plot(res.path[:, 0, 0], res.path[:, 0, 1], "r-", lw=2, label="leader")
        for j in range(1, res.path.shape[1]):
            ax.plot(res.path[:, j, 0], res.path[:, j, 1], "-", lw=1, label=f"follower {j}")
        ax.set_title(f"{res.formation} (seed {res.rows[0]['seed']})")
    axes.ravel()[0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    files.append(out / "nav_paths.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    res = results[0]
    assert res.errors is not None
    t = np.arange(len(res.errors)) * dt
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    labels = ("e_d [m]", "e_β [°]", "e_θ [°]")
    for i, ax in enumerate(axes):
        scale = 1.0 if i == 0 else 180.0 / np.pi
        for j in range(res.errors.shape[1]):
            ax.plot(t, scale * res.errors[:, j, i], lw=1, label=f"follower {j + 1}")
        ax.set_ylabel(labels[i])
    axes[0].legend(fontsize=7, ncol=4)
    axes[0].set_title(f"Formation errors, {res.formation} formation (Fig. 5.11)")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    files.append(out / "nav_errors.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    n_f = len(res.follower_states[0])
    fig, axes = plt.subplots(n_f + 1, 1, figsize=(10, 1.6 * (n_f + 1)), sharex=True)
    t = np.arange(len(res.leader_states)) * dt
    axes[0].step(t, [_ORDER[s] for s in res.leader_states], where="post", color="r")
    axes[0].set_yticks(range(6), list(_ORDER))
    axes[0].set_ylabel("leader")
    for j in range(n_f):
        axes[j + 1].step(t, [_FORDER[s[j]] for s in res.follower_states], where="post")
        axes[j + 1].set_yticks(range(6), list(_FORDER))
        axes[j + 1].set_ylabel(f"follower {j + 1}")
    axes[0].set_title(f"DES states, {res.formation} formation (Fig. 5.12)")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    files.append(out / "nav_des.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)
    return files


def make_gif(
    formation: str,
    n_followers: int,
    max_steps: int,
    path: pathlib.Path,
    every: int = 4,
    seed: int = 0,
) -> pathlib.Path:
    """GIF of one seed of one formation (single env, ``render_mode="rgb_array"``)."""
    from controllers import expert_policy
    from formation_env.env import FormationEnv
    from formation_env.render import save_gif

    env = FormationEnv(
        scenario="office",
        leader="des",
        formation=formation,
        n_followers=n_followers,
        max_cycles=max_steps,
        render_mode="rgb_array",
    )
    obs, _ = env.reset(seed=seed)
    expert = expert_policy("des", env)
    frames = [env.render()]
    for k in range(max_steps):  # bounded
        obs, _, term, trunc, _ = env.step(expert(obs))
        if k % every == 0:
            frames.append(env.render())
        if any(term.values()) or any(trunc.values()):
            break
    env.close()
    return save_gif(frames, path, fps=10 * 1 // 1)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="worlds per formation (default: 20)")
    parser.add_argument(
        "--base-seed",
        type=int,
        default=0,
        help="seed of world 0; world b gets base + b (default: 0)",
    )
    parser.add_argument(
        "--formations",
        nargs="+",
        default=list(FORMATIONS),
        choices=FORMATIONS,
        help="formations to run (default: all four)",
    )
    parser.add_argument("--n-followers", type=int, default=4, help="followers (default: 4)")
    parser.add_argument(
        "--form",
        choices=("static", "dynamic"),
        default="static",
        help="form of the followers' extended controllers, Eq. 5.6/5.8 or 5.10/5.12 "
        "(default: static)",
    )
    parser.add_argument(
        "--max-steps", type=int, default=1000, help="step limit per run, dt 0.1 s (default: 1000)"
    )
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        default=pathlib.Path("results/navigation"),
        help="output directory (default: results/navigation)",
    )
    parser.add_argument("--quick", action="store_true", help="4 seeds, line and wedge")
    parser.add_argument("--no-gif", action="store_true", help="skip the GIF of the first run")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.formations = 4, ["line", "wedge"]
    from tqdm import tqdm

    args.out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    results = []
    with tqdm(total=args.max_steps * len(args.formations), desc="navigation", unit="step") as bar:
        for shape in args.formations:
            results.append(
                run_formation(
                    shape,
                    args.seeds,
                    args.n_followers,
                    args.max_steps,
                    bar,
                    base_seed=args.base_seed,
                    form=args.form,
                )
            )
    rows = [r for res in results for r in res.rows]
    with open(args.out / "navigation.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    table = summary_table(results)
    files = plot_results(results, args.out, 0.1)
    if not args.no_gif:
        files.append(
            make_gif(
                args.formations[0],
                args.n_followers,
                args.max_steps,
                args.out / "nav_run.gif",
                seed=args.base_seed,
            )
        )
    elapsed = time.time() - start
    text = (
        f"# Chapter 5 navigation (office, {args.seeds} seeds from {args.base_seed}, "
        f"{args.n_followers} followers, {args.form} extended controllers)\n\n"
        f"{table}\n\nRuntime: {elapsed:.0f} s. Figures: " + ", ".join(str(f) for f in files) + "\n"
    )
    (args.out / "navigation.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
