"""Train formation followers with RLlib (PPO, one policy shared by every follower).

The env is the PettingZoo ``parallel_env`` through RLlib's ``ParallelPettingZooEnv``
(``pip install "formation-env[distributed]"``, i.e. ``ray[rllib]``). Two behaviours of
that wrapper (Ray 2.61) are checked here and in ``tests/learning/test_rllib.py``:

* it writes ``"__all__"`` into the terminations/truncations dicts the env returned.
  :class:`~formation_env.env.FormationEnv` returns fresh dicts every step, so this
  mutation never leaks into the env's state;
* its ``render()`` calls ``par_env.render(self.render_mode)`` with an argument, while a
  PettingZoo env's ``render()`` takes none. :class:`FormationRLlibEnv` overrides it.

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
from typing import Any

SHARED_POLICY = "shared_follower"


def _wrapper_base() -> type:
    try:
        from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    except ImportError as exc:
        raise ImportError(
            "train_rllib needs ray[rllib]: pip install 'formation-env[distributed]' "
            "(keep torch==2.13.0 on the same command line)"
        ) from exc
    return ParallelPettingZooEnv


class FormationRLlibEnv(_wrapper_base()):  # type: ignore[misc]
    """RLlib's ``ParallelPettingZooEnv`` around :class:`formation_env.FormationEnv`.

    Args:
        env_config: FormationConfig fields (RLlib passes its ``env_config`` dict here).
    """

    def __init__(self, env_config: dict[str, Any] | None = None) -> None:
        import formation_env

        cfg = dict(env_config or {})
        render_mode = cfg.pop("render_mode", None)
        self.render_mode = render_mode
        super().__init__(formation_env.parallel_env(render_mode=render_mode, **cfg))

    def render(self) -> Any:
        """Render without the mode argument RLlib's wrapper would pass."""
        return self.par_env.render()


def build_config(args: argparse.Namespace, env_config: dict[str, Any]) -> Any:
    """The RLlib ``PPOConfig``: one shared policy for every follower."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return (
        PPOConfig()
        .environment(FormationRLlibEnv, env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=args.env_runners, rollout_fragment_length="auto")
        .training(
            train_batch_size_per_learner=args.batch_size,
            minibatch_size=min(args.batch_size, 512),
            num_epochs=args.epochs,
            lr=3e-4,
            gamma=0.98,
        )
        .multi_agent(
            policies={SHARED_POLICY},
            policy_mapping_fn=lambda agent_id, episode, **kw: SHARED_POLICY,
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    SHARED_POLICY: RLModuleSpec(
                        model_config=DefaultModelConfig(fcnet_hiddens=[64, 64])
                    )
                }
            )
        )
        .debugging(seed=args.seed)
    )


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

    if args.address is None:
        ray.init(num_cpus=max(1, args.env_runners + 1), include_dashboard=False,
                 log_to_driver=False)
    else:
        ray.init(address=args.address)
    env_config = {
        "formation": "table3_1",
        "leader": args.leader,
        "leader_info": "communicated",
        "max_cycles": args.max_cycles,
    }
    algo = build_config(args, env_config).build_algo()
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
