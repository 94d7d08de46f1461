"""Train a shared-policy PPO follower on a benchmark task, on the raw observation.

The env is the task's (:mod:`formation_env.tasks`: ``keep``, ``keep_measured`` …) on its
training seeds, every follower of every world one SB3 sub-env with one shared policy
(:mod:`formation_env.integrations.sb3`), features ``"raw"``: the env's own fields (the
task's ``ego_obs`` included), all of them or the ones ``--fields`` names
(:class:`formation_env.integrations.sb3.FieldSelection`, e.g. ``--fields slot_ego
leader_ego velocity slot``; saved in the model's ``.json`` as ``fields``). Rewards are
scaled by SB3's ``VecNormalize`` unless ``--no-norm-reward``, and so are the observations
unless ``--no-norm-obs``
(their running mean and variance are then saved in the ``.json`` as ``obs_norm``);
:class:`formation_env.integrations.sb3.SB3Policy` applies both. With
``--no-norm-obs``, ``--obs-scale slot_ego=0.2 velocity=0.3,0.1`` divides selected fields
by fixed physical scales instead (one per field or per element, clipped to ±10; saved as
``obs_norm`` with mean 0). ``--estimator ekf``
wraps the env in ``estimators.VectorLeaderStateEstimator`` (``keep_measured``). The
formation reward is reweighted through ``RewardConfig`` (``--w-d``, ``--w-beta``) as in
``examples/train_sb3_ppo.py``, whose PPO settings this script shares. ``--max-cycles``
and ``--warmup-steps`` shorten the *training* episodes (more resets, fewer steps spent
metres from the slot); the learning curve and the benchmark score the task's own.
``--init MODEL`` starts from another model's weights (actor, critic and log σ, e.g. a
behaviour clone of ``examples/bc.py --task``); its ``.json`` must name the same
``fields``, the same ``estimator`` and, as ``--no-norm-obs`` is then required, the same
fixed ``obs_norm`` (``--obs-scale``), so the policy sees the inputs it was fitted on. The curve's
``env_steps`` then count on from the model's own ``env_steps`` (its ``.json``; a clone's
labelled and critic world-steps), so the two curves join.

::

    python examples/train_task_ppo.py --task keep --seed 0 --total-timesteps 50000000 \\
        --max-cycles 300 --warmup-steps 50 --no-norm-obs --lr 1e-3 \\
        --fields slot_ego leader_ego velocity slot \\
        --obs-scale slot_ego=0.2 leader_ego=1,1,1,0.3,0.1 velocity=0.3,0.1 \\
        --max-minutes 17 --output runs/bench/ppo_keep_s0.zip

Writes ``--output`` (SB3 zip), its ``.json`` (task, features, estimator, obs_norm,
reward, timesteps, wall and CPU seconds, the command) and ``<output>.curve.csv``: every
``--curve-every`` env-steps (world steps; an SB3 timestep is one follower's step) the
deterministic policy is scored by :func:`baselines.benchmark.evaluate` on
``--curve-episodes`` episodes of the task's *training* seeds from
:data:`CURVE_SEED` (never the benchmark's evaluation seeds): success rate and RMS e_d.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

from train_sb3_ppo import add_ppo_arguments, make_model

#: First training seed of the learning-curve episodes (clear of the training worlds,
#: which are seeded 0, 1, … by ``--seed`` × 1000).
CURVE_SEED = 900_000


def _normalizer(
    venv: Any, gamma: float, norm_obs: bool, norm_reward: bool = True
) -> tuple[Any, dict[str, Any]]:
    """``VecNormalize`` of rewards (returns scaled to unit variance) if ``norm_reward``
    and of observations if ``norm_obs``."""
    from stable_baselines3.common.vec_env import VecNormalize

    norm = VecNormalize(venv, norm_obs=norm_obs, norm_reward=norm_reward, clip_obs=10.0,
                        gamma=gamma)
    return norm, {"clip": 10.0, "epsilon": float(norm.epsilon)}


def obs_norm(norm: Any, settings: dict[str, Any]) -> dict[str, Any] | None:
    """The JSON form of a VecNormalize's observation statistics (None: not normalised)."""
    if not norm.norm_obs:
        return None
    rms = norm.obs_rms
    return {
        "mean": [float(x) for x in rms.mean],
        "var": [float(x) for x in rms.var],
        **settings,
    }


def scale_norm(
    scales: list[str], fields: list[str], sizes: list[int]
) -> dict[str, Any]:
    """The fixed ``obs_norm`` (mean 0, std = scale) of ``--obs-scale FIELD=S[,S…]``: each
    FIELD one of ``fields`` (``sizes`` elements), S one scale for all its elements or one
    per element; elements of fields not named keep scale 1.

    Raises:
        ValueError: a FIELD not in ``fields``, a scale that is not a number > 0, or a
            count of scales that is neither 1 nor the field's size.
    """
    per = dict(zip(fields, sizes))
    start = dict(zip(fields, [sum(sizes[:i]) for i in range(len(sizes))]))
    std = [1.0] * sum(sizes)
    for item in scales:
        name, _, vals = item.partition("=")
        if name not in per:
            raise ValueError(f"--obs-scale {item!r}: {name!r} is not one of --fields {fields}")
        try:
            s = [float(v) for v in vals.split(",")]
        except ValueError:
            s = []
        if not s or not all(x > 0 for x in s) or len(s) not in (1, per[name]):
            raise ValueError(
                f"--obs-scale {item!r}: give one scale > 0, or {per[name]} (one per "
                f"element of {name!r}), after '='"
            )
        for i in range(per[name]):
            std[start[name] + i] = s[i] if len(s) > 1 else s[0]
    return {"mean": [0.0] * len(std), "var": [x * x for x in std], "clip": 10.0,
            "epsilon": 0.0}


def parse_task(p: argparse.ArgumentParser, name: str, estimator: str | None) -> Any:
    """The training task ``name`` (:func:`formation_env.tasks.training_task`), with
    ``estimator`` checked against it and the filters: a bad one is a usage error of ``p``."""
    from formation_env.tasks import training_task

    try:
        task = training_task(name)
    except ValueError as exc:
        p.error(str(exc))
    if estimator:
        from estimators import FILTERS

        if not task.estimators:
            p.error(f"task {task.name!r} does not allow estimator wrappers")
        if estimator not in FILTERS:
            p.error(f"--estimator must be one of {list(FILTERS)}, got {estimator!r}")
    return task


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description="PPO (SB3) on a benchmark task, raw observation.")
    p.add_argument("--task", required=True, help="a task of formation_env.tasks")
    p.add_argument("--total-timesteps", type=int, required=True, help="SB3 timesteps")
    p.add_argument("--output", type=Path, required=True, help="model .zip path")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--estimator", default=None, help="filter name for the estimator wrapper")
    p.add_argument("--num-worlds", type=int, default=32)
    p.add_argument("--max-cycles", type=int, default=None,
                   help="training episode length (default: the task's)")
    p.add_argument("--warmup-steps", type=int, default=None,
                   help="training episodes' leader warm-up (default: the task's)")
    p.add_argument("--fields", nargs="+", default=None, metavar="FIELD",
                   help="the observation fields the policy sees, obs_layout names "
                        "('name' or 'name[i:j]'; default: all)")
    add_ppo_arguments(p)
    p.add_argument("--no-norm-obs", action="store_true",
                   help="feed the observation as it is (VecNormalize scales rewards only)")
    p.add_argument("--no-norm-reward", action="store_true",
                   help="train on the rewards as they are (e.g. with --init from a clone, "
                        "whose critic was fitted to unscaled returns)")
    p.add_argument("--obs-scale", nargs="+", default=None, metavar="FIELD=S",
                   help="with --no-norm-obs: divide a --fields entry by S (one, or one per "
                        "element, comma-separated), clip to ±10")
    p.add_argument("--curve-every", type=int, default=100_000, help="env-steps; 0: no curve")
    p.add_argument("--curve-episodes", type=int, default=6)
    p.add_argument("--init", type=Path, default=None, metavar="MODEL",
                   help="warm-start weights (an SB3 .zip with its .json, e.g. examples/bc.py "
                        "--task); needs --no-norm-obs and the model's --fields/--obs-scale")
    p.add_argument("--max-minutes", type=float, default=30.0, help="wall-time limit")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    task = parse_task(p, args.task, args.estimator)
    if args.total_timesteps < 1:
        p.error(f"--total-timesteps must be >= 1, got {args.total_timesteps}")
    if args.obs_scale and not (args.fields and args.no_norm_obs):
        p.error("--obs-scale needs --fields and --no-norm-obs (a fixed scale, not VecNormalize's)")
    if args.init is not None and not args.no_norm_obs:
        p.error("--init needs --no-norm-obs (the model was fitted on fixed inputs, not on "
                "this run's VecNormalize statistics)")

    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    from baselines.benchmark import evaluate
    from baselines.policies import Policy
    from formation_env import RewardConfig
    from formation_env.integrations.sb3 import SB3Policy, policy_transform, save_metadata

    torch.set_num_threads(1)
    t0, c0 = time.perf_counter(), time.process_time()
    env_cfg = task.env_config()
    if args.max_cycles is not None:
        env_cfg["max_cycles"] = args.max_cycles
    if args.warmup_steps is not None:
        env_cfg["warmup_steps"] = args.warmup_steps
    reward = RewardConfig(w_d=args.w_d, w_beta=args.w_beta, w_theta=args.w_theta,
                          w_rate=args.w_rate)
    fixed = None
    try:
        if args.obs_scale:
            from formation_env.integrations.sb3 import FieldSelection
            from formation_env.vector import FormationVectorEnv

            probe: Any = FormationVectorEnv(1, **env_cfg)
            if args.estimator:
                from estimators.wrappers import VectorLeaderStateEstimator

                probe = VectorLeaderStateEstimator(probe, filter=args.estimator)
            sel = FieldSelection.for_env(args.fields, probe)
            fixed = scale_norm(args.obs_scale, sel.fields, sel.sizes)
        model = make_model(
            {**env_cfg, "reward": reward}, seed=args.seed, features="raw", fields=args.fields,
            obs_norm=fixed,
            estimator=args.estimator, num_worlds=args.num_worlds, n_steps=args.n_steps,
            batch_size=args.batch_size, n_epochs=args.n_epochs, learning_rate=args.lr,
            gamma=args.gamma, log_std_init=args.log_std_init, net=tuple(args.net),
        )
    except ValueError as exc:
        p.error(str(exc))
    offset = 0  # env-steps before this run (the --init model's)
    if args.init is not None:
        from formation_env.integrations.sb3 import load_metadata

        try:
            init_meta = load_metadata(args.init)
        except FileNotFoundError as exc:
            p.error(str(exc))
        mine = {"features": "raw", "fields": args.fields, "obs_norm": fixed,
                "estimator": args.estimator}
        for key, want in mine.items():
            if init_meta.get(key) != want:
                p.error(f"--init {args.init}: its {key} is {init_meta.get(key)!r}, this run's "
                        f"is {want!r} (give the --fields/--obs-scale/--estimator it was "
                        "trained with)")
        try:
            model.set_parameters(str(args.init), exact_match=True, device="cpu")
        except (RuntimeError, ValueError) as exc:  # another net shape
            p.error(f"--init {args.init}: {exc}")
        offset = int(init_meta.get("env_steps", 0))
    raw_env = model.get_env()
    norm, norm_settings = _normalizer(raw_env, model.gamma, not args.no_norm_obs,
                                      not args.no_norm_reward)
    model.set_env(norm)
    model.env.seed(args.seed * 1000)  # training worlds: seeds seed·1000 + b
    A = raw_env.A
    curve_path = Path(str(args.output) + ".curve.csv")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    header = ["env_steps", "timesteps", "minutes", "cpu_minutes", "success_rate", "rms_e_d"]
    with curve_path.open("w", newline="") as fh:
        csv.writer(fh).writerow(header)

    def score() -> dict[str, Any]:
        frozen = obs_norm(norm, norm_settings) or fixed

        def make(env: Any, seed: int) -> tuple[Any, Policy]:
            if args.estimator:
                from estimators.wrappers import VectorLeaderStateEstimator

                env = VectorLeaderStateEstimator(env, filter=args.estimator)
            pol = SB3Policy(model, policy_transform("raw", env, frozen, args.fields))
            return env, Policy("ppo", pol.act_batch)

        return evaluate(task, make, args.curve_episodes, CURVE_SEED, split="train",
                        label="ppo")

    class Curve(BaseCallback):
        """tqdm bar, wall-time limit, learning curve."""

        def __init__(self) -> None:
            super().__init__()
            self.next = offset
            self.bar: Any = None

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=args.total_timesteps, unit="step", mininterval=5.0,
                            file=sys.stderr, disable=args.no_progress)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            env_steps = offset + self.num_timesteps // A
            minutes = (time.perf_counter() - t0) / 60
            if args.curve_every > 0 and env_steps >= self.next:
                self.next += args.curve_every
                row = score()
                vals = [env_steps, self.num_timesteps, round(minutes, 2),
                        round((time.process_time() - c0) / 60, 2),
                        row["success_rate"], row["rms_e_d"]]
                with curve_path.open("a", newline="") as fh:
                    csv.writer(fh).writerow(vals)
                self.bar.set_postfix_str(
                    f"success {row['success_rate']:.2f}, e_d {row['rms_e_d']:.4f} m"
                )
            return minutes < args.max_minutes

        def _on_training_end(self) -> None:
            self.bar.close()

    curve = Curve()
    model.learn(args.total_timesteps, callback=curve)
    model.save(str(args.output))
    final = score()
    minutes = (time.perf_counter() - t0) / 60
    cpu = (time.process_time() - c0) / 60
    with curve_path.open("a", newline="") as fh:
        csv.writer(fh).writerow([offset + model.num_timesteps // A, model.num_timesteps,
                                 round(minutes, 2), round(cpu, 2),
                                 final["success_rate"], final["rms_e_d"]])
    command = "python examples/train_task_ppo.py " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    save_metadata(args.output, {
        "algo": "PPO",
        "task": task.id,
        "features": "raw",
        "fields": args.fields,
        "estimator": args.estimator,
        "obs_norm": obs_norm(norm, norm_settings) or fixed,
        "norm_reward": not args.no_norm_reward,
        "env": {k: v for k, v in env_cfg.items()},
        "reward": reward.__dict__,
        "ppo": {"n_steps": args.n_steps, "batch_size": args.batch_size,
                "n_epochs": args.n_epochs, "lr": args.lr, "gamma": args.gamma,
                "log_std_init": args.log_std_init, "net": list(args.net),
                "num_worlds": args.num_worlds},
        "timesteps": int(model.num_timesteps),
        "env_steps": int(offset + model.num_timesteps // A),
        "init_env_steps": offset,
        "seconds": round(minutes * 60, 1),
        "cpu_seconds": round(cpu * 60, 1),
        "command": command,
        "init": None if args.init is None else str(args.init),
        "torch_threads": 1,
    })
    print(json.dumps({"saved": str(args.output), "timesteps": int(model.num_timesteps),
                      "minutes": round(minutes, 1), "cpu_minutes": round(cpu, 1),
                      "success_rate": final["success_rate"], "rms_e_d": final["rms_e_d"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
