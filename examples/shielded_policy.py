"""A learned follower behind the DES safety shield, in a world it was not trained for.

::

    python examples/shielded_policy.py [--model examples/models/ppo_follower.zip]
        [--worlds 8] [--formation wedge] [--seed 0] [--gif results/shield/shielded.gif]

The shipped PPO follower was trained in the empty ``open`` world. Here it drives four
followers through the ``office`` behind the DES leader, once bare and once wrapped in
:class:`controllers.navigation.follower.ShieldedPolicy`: in the obstacle and wall
states of the follower's DES the expert's action replaces the policy's, the policy's
speed always passes the braking-distance governor, and the policy sees the team's
reference as its slot. Prints a Markdown table (follower
collisions, collision-free worlds, goals, how often the shield overrode the policy) and,
with ``--gif``, records world ``--seed`` shielded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def office(formation: str) -> dict[str, Any]:
    """The env settings of both runs: four followers behind the DES leader."""
    return {
        "scenario": "office",
        "leader": "des",
        "formation": formation,
        "n_followers": 4,
        "leader_info": "communicated",
        "max_cycles": 600,
    }


def run(model: Path, worlds: int, formation: str, seed: int, shield: bool, bar: Any) -> dict:
    """One batch of office runs; metrics are counted until each world's leader arrives."""
    from controllers.navigation.follower import ShieldedPolicy, des_expert
    from formation_env.integrations.sb3 import SB3Policy
    from formation_env.vector import FormationVectorEnv

    env = FormationVectorEnv(worlds, **office(formation))
    obs, _ = env.reset(seed=seed)
    policy = ShieldedPolicy(SB3Policy.load(model, env), des_expert(env), enabled=shield)
    live, reached = np.ones(worlds, bool), np.zeros(worlds, bool)
    hits = np.zeros(worlds, np.int64)
    steps = 0
    for _ in range(600):  # bounded by max_cycles
        out = env.sim.step(policy.act_batch(obs))
        obs = out.obs
        steps += int(live.sum())
        hits[live] = env.sim.collisions[live, 1:].sum(-1)
        reached |= live & env.sim.goal_reached  # the leader arrived
        live &= ~(env.sim.goal_reached | out.truncated)
        bar.update(1)
        if not live.any():
            break
    return {
        "hits": hits,
        "reached": reached,
        "override_share": policy.overrides / max(steps * 4, 1),
    }


def record_gif(model: Path, formation: str, seed: int, path: Path) -> Path:
    """World ``seed``, shielded, rendered to a GIF."""
    from controllers.navigation.follower import ShieldedPolicy, des_expert
    from formation_env.env import FormationEnv
    from formation_env.gif import save_gif
    from formation_env.integrations.sb3 import SB3Policy

    env = FormationEnv(**office(formation), render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    policy = ShieldedPolicy(SB3Policy.load(model, env), des_expert(env))
    agents = list(env.possible_agents)
    frames = [env.render()]
    for k in range(600):  # bounded by max_cycles
        act = policy.act_batch(np.stack([obs[a] for a in agents])[None])[0]
        obs, _, term, trunc, _ = env.step({a: act[i] for i, a in enumerate(agents)})
        if k % 4 == 0:
            frames.append(env.render())
        if any(term.values()) or any(trunc.values()) or env.sim.goal_reached[0]:
            break
    env.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_gif(frames, path, fps=10)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--model",
        type=Path,
        default=ROOT / "examples" / "models" / "ppo_follower.zip",
        help="SB3 .zip with its .json (default: the shipped PPO follower)",
    )
    p.add_argument("--worlds", type=int, default=8, help="office worlds (default: 8)")
    p.add_argument("--formation", default="wedge", help="formation (default: wedge)")
    p.add_argument("--seed", type=int, default=0, help="seed of world 0 (default: 0)")
    p.add_argument("--gif", type=Path, default=None, help="write a GIF of world --seed")
    args = p.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import torch
    from tqdm import tqdm

    torch.set_num_threads(1)
    rows = []
    with tqdm(total=1200, desc="office", unit="step") as bar:
        for shield in (False, True):
            r = run(args.model, args.worlds, args.formation, args.seed, shield, bar)
            rows.append((shield, r))
    n = args.worlds
    print(f"\n{args.model.name}, office, {args.formation}, {n} worlds from seed {args.seed}\n")
    print("| policy | follower collisions | collision-free worlds | goals | shield overrides |")
    print("|---|---|---|---|---|")
    for shield, r in rows:
        name = "shielded" if shield else "bare"
        print(
            f"| {name} | {int(r['hits'].sum())} ({r['hits'].mean():.1f} per world) "
            f"| {int((r['hits'] == 0).sum())}/{n} | {int(r['reached'].sum())}/{n} "
            f"| {100 * r['override_share']:.0f} % of follower-steps |"
        )
    if args.gif is not None:
        print(f"\nGIF: {record_gif(args.model, args.formation, args.seed, args.gif)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
