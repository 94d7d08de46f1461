"""Train formation followers with RLlib (PPO, one policy shared by every follower).

The env and the config come from :mod:`formation_env.integrations.rllib`
(``pip install "formation-env[distributed]"``, i.e. ``ray[rllib]``).

It trains a benchmark task of :mod:`formation_env.tasks` (``--task``, default
``obstacles``: a wedge of 3 followers behind the DES leader, to a goal behind 16
seeded circles) with ``--env-runners`` Ray workers sampling in parallel (default 2),
each running its own copy of the task's env.

Local (Ray started in-process, ``--env-runners`` + 1 CPUs)::

    python examples/train_rllib.py --task obstacles --env-runners 2 --iterations 20 \\
        --output runs/rllib

On a cluster, start Ray on the head node, join the workers, then point the script at it::

    ray start --head --port=6379                      # on the head node
    ray start --address=HEAD_IP:6379                  # on every worker node
    python examples/train_rllib.py --address HEAD_IP:6379 --env-runners 8 --iterations 200

(``--address auto`` joins a Ray already running on this machine.) ``history.json`` in
``--output`` holds one row per iteration: env-steps sampled, mean episode return,
seconds and the number of healthy env runners.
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
    p.add_argument("--task", default="obstacles", help="a task of formation_env.tasks")
    p.add_argument("--env-runners", type=int, default=2, help="0: sample in the driver")
    p.add_argument("--batch-size", type=int, default=4000)
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--leader", default=None, help="override the task's leader")
    p.add_argument("--max-cycles", type=int, default=None, help="override the episode length")
    args = p.parse_args(argv)
    if args.iterations < 1:
        p.error(f"--iterations must be >= 1, got {args.iterations}")
    if args.env_runners < 0:
        p.error(f"--env-runners must be >= 0, got {args.env_runners}")
    from formation_env.tasks import training_task

    try:
        task = training_task(args.task)
    except ValueError as exc:
        p.error(str(exc))

    import ray

    from formation_env.integrations.rllib import ppo_config

    if args.address is None:
        ray.init(
            num_cpus=max(1, args.env_runners + 1), include_dashboard=False, log_to_driver=False
        )
    else:
        ray.init(address=args.address)
    env_config = task.env_config()
    for key, value in (("leader", args.leader), ("max_cycles", args.max_cycles)):
        if value is not None:
            env_config[key] = value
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
                "env_runners": algo.env_runner_group.num_healthy_remote_workers(),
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
