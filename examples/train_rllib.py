"""Train formation followers with RLlib (PPO, one policy shared by every follower).

The env and the config come from :mod:`formation_env.integrations.rllib`
(``pip install "formation-env[distributed]"``, i.e. ``ray[rllib]``).

Local (Ray started in-process)::

    python examples/train_rllib.py --iterations 20 --output runs/rllib

On a cluster, start Ray on the head node, join the workers, then point the script at it::

    ray start --head --port=6379                      # on the head node
    ray start --address=HEAD_IP:6379                  # on every worker node
    python examples/train_rllib.py --address HEAD_IP:6379 --env-runners 8 --iterations 200

(``--address auto`` joins a Ray already running on this machine.)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description="RLlib PPO on formation_env, shared follower policy.")
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--output", type=Path, default=Path("runs/rllib"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--address", default=None, help="Ray cluster address (default: local Ray)")
    p.add_argument("--env-runners", type=int, default=0, help="0: sample in the driver")
    p.add_argument("--batch-size", type=int, default=4000)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--leader", default="vc_wc")
    p.add_argument("--max-cycles", type=int, default=500)
    args = p.parse_args(argv)
    if args.iterations < 1:
        p.error(f"--iterations must be >= 1, got {args.iterations}")

    import ray

    from formation_env.integrations.rllib import ppo_config

    if args.address is None:
        ray.init(
            num_cpus=max(1, args.env_runners + 1), include_dashboard=False, log_to_driver=False
        )
    else:
        ray.init(address=args.address)
    env_config = {
        "formation": "table3_1",
        "leader": args.leader,
        "leader_info": "communicated",
        "max_cycles": args.max_cycles,
    }
    algo = ppo_config(
        env_config,
        env_runners=args.env_runners,
        batch_size=args.batch_size,
        epochs=args.epochs,
        seed=args.seed,
    ).build_algo()
    history = []
    t0 = time.perf_counter()
    try:
        for it in range(args.iterations):
            res = algo.train()
            runners = res.get("env_runners", {})
            row = {
                "iteration": it + 1,
                "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                "episode_return_mean": runners.get("episode_return_mean"),
                "seconds": round(time.perf_counter() - t0, 1),
            }
            history.append(row)
            print(json.dumps(row), flush=True)
        args.output.mkdir(parents=True, exist_ok=True)
        algo.save_to_path(str(args.output.resolve()))
        (args.output / "history.json").write_text(json.dumps(history, indent=1))
        print(f"saved {args.output}")
    finally:
        algo.stop()
        ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
