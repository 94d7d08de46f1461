"""Train PPO followers (leader scripted) with Stable-Baselines3 on the native VecEnv.

Every follower of every world is one SB3 sub-env with one shared policy
(:mod:`formation_env.integrations.sb3`). Defaults are the shipped model's: five followers in
``table3_1`` on ``open``, leader ``vc_wc`` communicated, tracking features, the
formation reward reweighted through ``RewardConfig`` (``--w-d``, ``--w-beta``,
``--w-theta``).

::

    python examples/train_sb3_ppo.py --total-timesteps 3000000 --output runs/ppo.zip --seed 0 \
        [--init examples/models/bc_follower.zip] [--tensorboard runs/tb] [--max-minutes 30]

Writes ``--output`` (SB3 zip) and its ``.json`` metadata (features, estimator, env
fields, the exact command), checkpoints every ``--checkpoint-every`` steps beside it,
and ``<output>.progress.csv`` with periodic evaluations (RMS e_d on vc_wc, one seed).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def env_kwargs(
    *,
    scenario: str = "open",
    formation: str = "table3_1",
    leader: str = "vc_wc",
    leader_info: str = "communicated",
    max_cycles: int = 500,
    w_d: float = 20.0,
    w_beta: float = 20.0,
    w_theta: float = 0.0,
    w_rate: float = 0.01,
) -> dict[str, Any]:
    """FormationConfig fields of the training env (reward shaped via RewardConfig only)."""
    from formation_env import RewardConfig

    return {
        "scenario": scenario,
        "formation": formation,
        "leader": leader,
        "leader_info": leader_info,
        "max_cycles": max_cycles,
        "reward": RewardConfig(w_d=w_d, w_beta=w_beta, w_theta=w_theta, w_rate=w_rate),
    }


def make_model(
    kwargs: dict[str, Any],
    *,
    seed: int,
    features: str = "tracking",
    fields: list[str] | None = None,
    obs_norm: dict[str, Any] | None = None,
    estimator: str | None = None,
    num_worlds: int = 32,
    n_steps: int = 128,
    batch_size: int = 4096,
    n_epochs: int = 5,
    learning_rate: float = 3e-4,
    gamma: float = 0.98,
    log_std_init: float = -1.0,
    net: tuple[int, ...] = (64, 64),
    tensorboard: str | None = None,
) -> Any:
    """A PPO model on the native SB3 VecEnv (``num_worlds`` × followers sub-envs);
    ``net`` is the hidden layers of both the policy's and the value's tanh MLP."""
    import torch
    from stable_baselines3 import PPO

    from formation_env.integrations.sb3 import sb3_vec_env

    selection = {"fields": fields, "obs_norm": obs_norm}  # raw-field selection, if any
    venv = sb3_vec_env(num_worlds, features=features, estimator=estimator,
                       **{k: v for k, v in selection.items() if v is not None}, **kwargs)
    return PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=batch_size,
        n_epochs=n_epochs,
        learning_rate=learning_rate,
        gamma=gamma,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        policy_kwargs={
            "net_arch": {"pi": list(net), "vf": list(net)},
            "activation_fn": torch.nn.Tanh,
            "log_std_init": log_std_init,
        },
        tensorboard_log=tensorboard,
        seed=seed,
        device="cpu",
        verbose=0,
    )


def quick_eval(model: Any, estimator: str | None, seeds: int = 1) -> float:
    """RMS e_d [m] on the vc_wc experiment (200 warm-up + 300 steps, ``seeds`` seeds)."""
    from baselines.compare import make_policy_env, run_policy
    from baselines.controllers import ExperimentConfig, metrics, summarize
    from formation_env.integrations.sb3 import SB3Policy

    cfg = ExperimentConfig(
        controllers=("blended_hybrid",), profiles=("vc_wc",), seeds=seeds,
        warmup_steps=200, steps=300,
    )
    env = make_policy_env(cfg, estimator)
    pol = SB3Policy(model, model.get_env().transform)
    run = run_policy("ppo", pol, cfg, env)
    return summarize(metrics(run, cfg))["avg"]["e_d"][0]


def _callbacks(args: argparse.Namespace, total: int) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
    from tqdm import tqdm

    class Progress(BaseCallback):
        """tqdm bar, wall-time limit and periodic evaluation to CSV."""

        def __init__(self) -> None:
            super().__init__()
            self.bar: Any = None
            self.t0 = time.perf_counter()
            self.next_eval = 0
            self.csv = Path(str(args.output) + ".progress.csv")
            self.rows: list[list[Any]] = []

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, unit="step", mininterval=2.0, file=sys.stderr,
                            disable=args.no_progress)
            with self.csv.open("w", newline="") as fh:
                csv.writer(fh).writerow(["timesteps", "minutes", "ep_rew_mean", "rms_e_d"])

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            minutes = (time.perf_counter() - self.t0) / 60.0
            if self.num_timesteps >= self.next_eval and args.eval_every > 0:
                self.next_eval += args.eval_every
                e_d = quick_eval(self.model, args.estimator)
                buf = self.model.ep_info_buffer
                rew = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
                row = [self.num_timesteps, round(minutes, 2), rew, e_d]
                with self.csv.open("a", newline="") as fh:
                    csv.writer(fh).writerow(row)
                self.bar.set_postfix_str(f"e_d {e_d:.4f} m, ep_rew {rew:.2f}")
                self.logger.record("eval/rms_e_d", e_d)
            return minutes < args.max_minutes

        def _on_training_end(self) -> None:
            self.bar.close()

    cbs: list[Any] = [Progress()]
    if args.checkpoint_every > 0:
        stem = Path(args.output).with_suffix("")
        cbs.append(
            CheckpointCallback(
                max(args.checkpoint_every // (args.num_worlds * 5), 1),
                str(stem.parent / (stem.name + "_ckpt")),
                name_prefix=stem.name,
            )
        )
    return CallbackList(cbs)


def add_ppo_arguments(p: argparse.ArgumentParser) -> None:
    """The reward weights and PPO settings both training scripts take."""
    p.add_argument("--w-d", type=float, default=20.0)
    p.add_argument("--w-beta", type=float, default=20.0)
    p.add_argument("--w-theta", type=float, default=0.0)
    p.add_argument("--w-rate", type=float, default=0.01)
    p.add_argument("--n-steps", type=int, default=128)
    p.add_argument("--batch-size", type=int, default=4096)
    p.add_argument("--n-epochs", type=int, default=5)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--log-std-init", type=float, default=-1.0)
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument("--net", type=int, nargs="+", default=[64, 64],
                   help="hidden layer sizes of the policy and value MLPs")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description="Train PPO formation followers (SB3, native VecEnv).")
    p.add_argument("--total-timesteps", type=int, required=True, help="SB3 timesteps (agent-steps)")
    p.add_argument("--output", type=Path, required=True, help="model .zip path")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="open")
    p.add_argument("--formation", default="table3_1")
    p.add_argument("--leader", default="vc_wc", help="leader profile during training")
    p.add_argument("--leader-info", default="communicated", choices=["communicated", "measured"])
    p.add_argument("--estimator", default=None, help="filter name for the estimator wrapper")
    p.add_argument("--features", default="tracking", choices=["tracking", "raw"])
    p.add_argument("--num-worlds", type=int, default=32)
    p.add_argument("--max-cycles", type=int, default=500)
    add_ppo_arguments(p)
    p.add_argument("--init", type=Path, default=None, help="warm-start weights (e.g. BC model)")
    p.add_argument("--tensorboard", default=None, help="TensorBoard log dir (optional)")
    p.add_argument("--checkpoint-every", type=int, default=500_000, help="0: no checkpoints")
    p.add_argument("--eval-every", type=int, default=250_000, help="0: no evaluations")
    p.add_argument("--max-minutes", type=float, default=30.0, help="wall-time limit")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.total_timesteps < 1:
        p.error(f"--total-timesteps must be >= 1, got {args.total_timesteps}")
    if args.features == "tracking" and args.leader_info == "measured" and args.estimator is None:
        p.error("--features tracking with --leader-info measured needs --estimator (e.g. srukf)")
    if args.tensorboard is not None:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            p.error("--tensorboard needs the tensorboard package: pip install tensorboard")

    import torch

    torch.set_num_threads(1)
    from formation_env.integrations.sb3 import save_metadata

    t0 = time.perf_counter()
    kwargs = env_kwargs(
        scenario=args.scenario, formation=args.formation, leader=args.leader,
        leader_info=args.leader_info, max_cycles=args.max_cycles, w_d=args.w_d,
        w_beta=args.w_beta, w_theta=args.w_theta, w_rate=args.w_rate,
    )
    model = make_model(
        kwargs, seed=args.seed, features=args.features, estimator=args.estimator,
        num_worlds=args.num_worlds, n_steps=args.n_steps, batch_size=args.batch_size,
        n_epochs=args.n_epochs, learning_rate=args.lr, gamma=args.gamma,
        log_std_init=args.log_std_init, net=tuple(args.net), tensorboard=args.tensorboard,
    )
    if args.init is not None:
        model.set_parameters(str(args.init), exact_match=True, device="cpu")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    model.learn(args.total_timesteps, callback=_callbacks(args, args.total_timesteps),
                tb_log_name=args.output.stem)
    model.save(str(args.output))
    seconds = time.perf_counter() - t0
    command = "python examples/train_sb3_ppo.py " + " ".join(sys.argv[1:] if argv is None else argv)
    save_metadata(args.output, {
        "algo": "PPO",
        "features": args.features,
        "estimator": args.estimator,
        "env": {k: v for k, v in kwargs.items() if k != "reward"},
        "reward": kwargs["reward"].__dict__,
        "init": None if args.init is None else str(args.init),
        "timesteps": int(model.num_timesteps),
        "seconds": round(seconds, 1),
        "command": command,
        "torch_threads": 1,
    })
    print(f"saved {args.output} after {model.num_timesteps} timesteps in {seconds / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
