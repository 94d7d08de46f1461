"""Scripted demo: an expert formation in a scenario, per-follower errors, a GIF.

    python examples/demo.py                 # open map, Table 3.1 formation, vd_wd leader
    python examples/demo.py --scenario office --formation wedge --n-followers 3 --leader route

Prints the RMS formation errors of every follower and writes ``<out>/<scenario>.gif``
and a PNG of the last frame.
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np
from tqdm import tqdm

import formation_env
from controllers import EXPERTS, expert_policy
from formation_env.gif import save_gif


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", default="open", choices=formation_env.world.MAPS)
    parser.add_argument("--formation", default="table3_1", help="shape name (default: table3_1)")
    parser.add_argument("--n-followers", type=int, default=5)
    parser.add_argument("--leader", default="vd_wd", help="leader profile (default: vd_wd)")
    parser.add_argument("--expert", default="blended_hybrid", choices=sorted(EXPERTS))
    parser.add_argument(
        "--leader-info", default="communicated", choices=["measured", "communicated"]
    )
    parser.add_argument("--steps", type=int, default=600, help="maximum steps (dt = 0.1 s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=3, help="record every k-th frame")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/demo"))
    args = parser.parse_args(argv)

    env = formation_env.parallel_env(
        scenario=args.scenario,
        formation=args.formation,
        n_followers=args.n_followers,
        leader=args.leader,
        leader_info=args.leader_info,
        max_cycles=args.steps,
        render_mode="rgb_array",
    )
    expert = expert_policy(args.expert, env)
    obs, infos = env.reset(seed=args.seed)
    expert.reset()
    frames, errors = [env.render()], []
    for step in tqdm(range(args.steps), desc=f"{args.scenario}/{args.expert}", unit="step"):
        obs, _, term, trunc, infos = env.step(expert(obs))
        errors.append([infos[a]["formation_error"] for a in env.possible_agents])
        if step % args.every == 0:
            frames.append(env.render())
        if any(term.values()) or any(trunc.values()):
            break
    frames.append(env.render())
    env.close()

    err = np.array(errors)  # (T, N, 3)
    rms = np.sqrt(np.mean(err**2, axis=0))
    print(
        f"\n{env.config.describe()}, expert {args.expert}, {len(err)} steps, "
        f"goal reached: {infos['follower_0']['goal_reached']}"
    )
    print("| follower | RMS e_d [m] | RMS e_beta [deg] | RMS e_theta [deg] | collisions |")
    print("|---|---|---|---|---|")
    for i, a in enumerate(env.possible_agents):
        print(
            f"| {a} | {rms[i, 0]:.3f} | {np.degrees(rms[i, 1]):.2f} | "
            f"{np.degrees(rms[i, 2]):.2f} | {infos[a]['collisions']} |"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    gif = save_gif(frames, args.out / f"{args.scenario}.gif", fps=15)
    import imageio.v3 as iio

    png = args.out / f"{args.scenario}.png"
    iio.imwrite(png, frames[-1])
    print(f"wrote {gif} ({len(frames)} frames) and {png}")


if __name__ == "__main__":
    main()
