"""MAPPO or IPPO followers through TorchRL on a benchmark task (``keep``, ``obstacles`` …).

TorchRL's multi-agent PPO recipe on :mod:`formation_env.integrations.torchrl` (B worlds
× N followers, group ``"followers"``): a :class:`~torchrl.modules.MultiAgentMLP` policy
shared by every follower (a ``TanhNormal`` on [-1, 1]²), a ``MultiAgentMLP`` critic,
:class:`~torchrl.objectives.ClipPPOLoss`, GAE and a ``SyncDataCollector``.

* ``--algo mappo``: the critic is centralised (``centralised=True``): each follower's
  value is read from the concatenated observations of all followers and, with
  ``--critic-state`` (the default), the world's global ``state()`` (every robot's
  ``[x, y, θ, v, ω]``, scaled by :data:`STATE_SCALE`); one critic head per follower
  (``share_params=False``), since each follower has its own reward.
* ``--algo ippo``: the critic sees each follower's own observation
  (``centralised=False``, shared by all followers).

Observations are the env's own fields (``--fields``, :class:`FieldSelection
<formation_env.integrations.sb3.FieldSelection>`) divided by fixed scales (``--obs-scale``,
as ``examples/train_task_ppo.py``); each task has defaults (:data:`DEFAULTS`). The env
is the task's (:func:`formation_env.tasks.training_task`) on training seeds
``seed·1000 + b``; ``--max-cycles``/``--warmup-steps`` shorten the *training* episodes
only. Every ``--curve-every`` env-steps (world steps) the deterministic policy is scored
by :func:`baselines.benchmark.evaluate` on the first ``--curve-episodes`` of the task's
evaluation seeds; at the end on ``--eval-episodes`` of them, through the policy kind
``torchrl:PATH`` of :mod:`baselines.policies`, as the benchmark scores it.

::

    python examples/train_torchrl.py --algo mappo --task keep --seed 0 \\
        --max-minutes 12 --total-frames 5000000 --out runs/torchrl/mappo_keep_s0

``--init CHECKPOINT`` starts the actor from a saved one (a behaviour clone of
``examples/bc.py --format torchrl``, or another run's ``policy.pt``): its ``n_agents``,
``n_inputs``, ``net``, ``share_params``, ``fields``, ``obs_norm`` and ``init_scale``
must be this run's, so the actor sees the inputs it was fitted on. The critic starts
fresh; ``--critic-warmup K`` fits it alone on the first K batches (the actor, and so
the data it collects, unchanged), so the first actor updates do not follow a random
critic's advantages. The curve's ``env_steps`` count on from the checkpoint's
``env_steps`` (a clone's labelled world-steps), so the two curves join.

Writes ``DIR/policy.pt`` (:func:`formation_env.integrations.torchrl.save_checkpoint`: the
actor and its settings), ``DIR/curve.csv`` (``env_steps, minutes, cpu_minutes,
success_rate, rms_e_d``; ``examples/plot_curves.py`` reads it) and ``DIR/run.json``
(the settings, the curve, the final benchmark row, wall and CPU minutes, the command).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

#: Per-task defaults: fields, scales, training episode length and warm-up.
DEFAULTS: dict[str, dict[str, Any]] = {
    "keep": {
        "fields": ["slot_ego", "leader_ego", "velocity", "slot"],
        "obs_scale": ["slot_ego=0.2", "leader_ego=1,1,1,0.3,0.1", "velocity=0.3,0.1"],
        "max_cycles": 300,
        "warmup_steps": 50,
    },
    "obstacles": {
        "fields": ["sonar", "slot_ego", "leader_ego", "velocity", "slot"],
        "obs_scale": ["sonar=7", "slot_ego=0.5", "leader_ego=2,2,1,0.3,0.3",
                      "velocity=0.3,0.3"],
        "max_cycles": None,
        "warmup_steps": None,
    },
}
#: Divisors of the global state's [x, y, θ, v, ω] per robot in the MAPPO critic.
STATE_SCALE = (10.0, 10.0, 3.14159, 0.5, 1.0)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="MAPPO / IPPO (TorchRL) on a benchmark task.")
    p.add_argument("--algo", required=True, choices=["mappo", "ippo"])
    p.add_argument("--task", required=True, help="a fixed-map task of formation_env.tasks")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--total-frames", type=int, default=5_000_000, help="env-steps (world steps)")
    p.add_argument("--max-minutes", type=float, default=30.0, help="wall-time limit")
    p.add_argument("--num-worlds", type=int, default=32)
    p.add_argument("--n-steps", type=int, default=128, help="steps per world per batch")
    p.add_argument("--minibatch", type=int, default=1024, help="env-steps per minibatch")
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument("--lmbda", type=float, default=0.95)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--entropy", type=float, default=1e-4)
    p.add_argument("--init-scale", type=float, default=0.4, help="initial action std")
    p.add_argument("--net", type=int, nargs="+", default=[64, 64], help="hidden layers")
    p.add_argument("--reward-scale", type=float, default=0.05,
                   help="multiplies rewards before GAE (the reward weights stay the task's)")
    p.add_argument("--w-d", type=float, default=20.0)
    p.add_argument("--w-beta", type=float, default=20.0)
    p.add_argument("--w-theta", type=float, default=0.0)
    p.add_argument("--w-rate", type=float, default=0.01)
    p.add_argument("--fields", nargs="+", default=None, metavar="FIELD",
                   help="observation fields (default: the task's, DEFAULTS)")
    p.add_argument("--obs-scale", nargs="+", default=None, metavar="FIELD=S",
                   help="fixed scales of --fields (default: the task's)")
    p.add_argument("--no-critic-state", dest="critic_state", action="store_false",
                   help="mappo: the critic sees the concatenated observations only")
    p.add_argument("--max-cycles", type=int, default=-1,
                   help="training episode length (default: the task's DEFAULTS; 0: the task's own)")
    p.add_argument("--warmup-steps", type=int, default=-1,
                   help="training leader warm-up (default: DEFAULTS; 0 keeps the task's)")
    p.add_argument("--curve-every", type=int, default=100_000, help="env-steps; 0: no curve")
    p.add_argument("--curve-episodes", type=int, default=8)
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--eval-cycles", type=int, default=None,
                   help="cut evaluation episodes to this many steps (smoke tests only)")
    p.add_argument("--init", type=Path, default=None, metavar="CHECKPOINT",
                   help="start the actor from this checkpoint (same fields, scales and net)")
    p.add_argument("--critic-warmup", type=int, default=0, metavar="K",
                   help="fit only the critic on the first K batches (0: none)")
    p.add_argument("--no-progress", action="store_true")
    return p


def task_inputs(
    p: argparse.ArgumentParser, name: str, fields: list[str] | None, obs_scale: list[str] | None
) -> tuple[Any, list[str] | None, list[str] | None]:
    """The training task ``name`` and the actor's fields and scales: those given, else
    the task's :data:`DEFAULTS` (its scales only when no fields are given). A bad task
    or scales without fields is a usage error of ``p``."""
    from formation_env.tasks import training_task

    try:
        task = training_task(name)
    except ValueError as exc:
        p.error(str(exc))
    defaults = DEFAULTS.get(task.name, {})
    chosen = fields or defaults.get("fields")
    scales = obs_scale if obs_scale is not None else (
        defaults.get("obs_scale") if fields is None else None)  # fmt: skip
    if scales and not chosen:
        p.error("--obs-scale needs --fields")
    return task, chosen, scales


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = _parser()
    args = p.parse_args(argv)
    for name in ("total_frames", "num_worlds", "n_steps", "minibatch", "epochs"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.critic_warmup < 0:
        p.error(f"--critic-warmup must be >= 0, got {args.critic_warmup}")
    task, fields, scales = task_inputs(p, args.task, args.fields, args.obs_scale)

    import torch
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torch import nn
    from torchrl.collectors import Collector  # SyncDataCollector before torchrl 0.15
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
    from torchrl.modules import MultiAgentMLP, ValueOperator
    from torchrl.objectives import ClipPPOLoss, ValueEstimators
    from tqdm import tqdm
    from train_task_ppo import scale_norm

    from baselines.benchmark import evaluate, shorten
    from baselines.policies import Policy
    from formation_env import RewardConfig
    from formation_env.integrations.torchrl import (
        GROUP,
        TorchRLPolicy,
        load_checkpoint,
        make_actor,
        save_checkpoint,
        torchrl_env,
    )

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    t0, c0 = time.perf_counter(), time.process_time()
    env_cfg = task.env_config()
    for key in ("max_cycles", "warmup_steps"):
        value = getattr(args, key)
        value = DEFAULTS.get(task.name, {}).get(key) if value < 0 else (value or None)
        if value is not None:
            env_cfg[key] = value
    reward = RewardConfig(w_d=args.w_d, w_beta=args.w_beta, w_theta=args.w_theta,
                          w_rate=args.w_rate)
    try:
        env = torchrl_env(args.num_worlds, fields=fields, reward=reward, **env_cfg)
        obs_norm = None
        if scales:
            sel = env.transform
            obs_norm = scale_norm(scales, sel.fields, sel.sizes)
            env.close()
            env = torchrl_env(args.num_worlds, fields=fields, obs_norm=obs_norm, reward=reward,
                              **env_cfg)
    except ValueError as exc:
        p.error(str(exc))
    env.set_seed(args.seed * 1000)  # training worlds: seeds seed·1000 + b
    N, F = env.N, int(env.transform.space.shape[0])
    S = int(env.observation_spec["state"].shape[-1])

    actor = make_actor(N, F, args.net, share_params=True, init_scale=args.init_scale)
    mine = {"n_agents": N, "n_inputs": F, "net": list(args.net), "share_params": True,
            "fields": list(fields or []) or None, "obs_norm": obs_norm,
            "init_scale": args.init_scale}
    offset = 0  # env-steps before this run (the --init checkpoint's)
    if args.init is not None:
        try:
            init_actor, init_meta = load_checkpoint(args.init)
        except (FileNotFoundError, ValueError) as exc:
            p.error(f"--init {args.init}: {exc}")
        for key, want in mine.items():
            if init_meta.get(key) != want:
                p.error(f"--init {args.init}: its {key} is {init_meta.get(key)!r}, this run's "
                        f"is {want!r} (give the --fields/--obs-scale/--net/--init-scale it "
                        "was trained with)")
        actor.load_state_dict(init_actor.state_dict())
        offset = int(init_meta.get("env_steps", 0))
    mappo = args.algo == "mappo"
    critic_keys = [(GROUP, "observation")]
    pre: list[Any] = []
    if mappo and args.critic_state:
        scale = torch.tensor(STATE_SCALE).repeat(S // 5)

        def agent_state(state: torch.Tensor) -> torch.Tensor:
            """The scaled global state, once per follower (B…, N, S)."""
            x = state / scale
            return x.unsqueeze(-2).expand(*x.shape[:-1], N, S)

        pre.append(TensorDictModule(agent_state, in_keys=["state"],
                                    out_keys=[(GROUP, "critic_state")]))
        critic_keys.append((GROUP, "critic_state"))
    n_in = F + (S if len(critic_keys) > 1 else 0)
    # centralised: every follower's observation (and the state, repeated per follower)
    # feed one head per follower; IPPO: one shared head on the follower's own input
    net = MultiAgentMLP(
        n_agent_inputs=n_in,
        n_agent_outputs=1, n_agents=N, centralised=mappo, share_params=not mappo,
        depth=len(args.net), num_cells=list(args.net), activation_class=nn.Tanh,
    )
    value = ValueOperator(net, in_keys=critic_keys, out_keys=[(GROUP, "state_value")])
    critic = TensorDictSequential(*pre, value) if pre else value

    frames = args.num_worlds * args.n_steps
    collector = Collector(
        env, actor, frames_per_batch=frames, total_frames=args.total_frames,
        device="cpu", storing_device="cpu", auto_register_policy_transforms=False,
    )
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(),
                          batch_size=min(args.minibatch, frames))
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=args.clip,
                       entropy_coeff=args.entropy, normalize_advantage=True,
                       normalize_advantage_exclude_dims=(-2,))  # per follower
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"),
                  sample_log_prob=(GROUP, "action_log_prob"), value=(GROUP, "state_value"),
                  done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.lmbda)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

    eval_task, eval_over = (task, {}) if args.eval_cycles is None else shorten(
        task, args.eval_cycles)
    meta: dict[str, Any] = {"algo": args.algo, "task": task.id, **mine}
    meta = {**{k: v for k, v in meta.items() if k != "init_scale"}, "estimator": None,
            "init_scale": args.init_scale}  # the key order of runs before --init

    def score(episodes: int) -> dict[str, Any]:
        pol = TorchRLPolicy(actor, env.transform)

        def make(venv: Any, seed: int) -> tuple[Any, Policy]:
            pol.transform = _transform_for(venv, fields, obs_norm)
            return venv, Policy(args.algo, pol.act_batch)

        return evaluate(eval_task, make, episodes, overrides=eval_over, label=args.algo)

    args.out.mkdir(parents=True, exist_ok=True)
    curve_path = args.out / "curve.csv"
    header = ["env_steps", "minutes", "cpu_minutes", "success_rate", "rms_e_d"]
    curve: list[dict[str, Any]] = []

    def log_point(env_steps: int) -> dict[str, Any]:
        row = score(args.curve_episodes)
        point = {"env_steps": env_steps,
                 "minutes": round((time.perf_counter() - t0) / 60, 2),
                 "cpu_minutes": round((time.process_time() - c0) / 60, 2),
                 "success_rate": row["success_rate"], "rms_e_d": row["rms_e_d"]}
        curve.append(point)
        with curve_path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=header)
            w.writeheader()
            w.writerows(curve)
        return point

    env_steps, next_point, batches = offset, offset, 0
    bar = tqdm(total=args.total_frames, unit="step", mininterval=5.0, file=sys.stderr,
               disable=args.no_progress)
    for data in collector:
        data["next", GROUP, "reward"] = data["next", GROUP, "reward"] * args.reward_scale
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        buffer.extend(data.reshape(-1))
        for _ in range(args.epochs):
            for _ in range(frames // buffer.batch_size):
                out = loss(buffer.sample())
                total = out["loss_critic"] if batches < args.critic_warmup else (
                    out["loss_objective"] + out["loss_critic"] + out["loss_entropy"])
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
                optim.zero_grad()
        collector.update_policy_weights_()
        batches += 1
        env_steps += data.numel()
        bar.update(data.numel())
        if args.curve_every > 0 and env_steps >= next_point:
            next_point += args.curve_every
            pt = log_point(env_steps)
            bar.set_postfix_str(f"success {pt['success_rate']:.2f}, e_d {pt['rms_e_d']:.4f} m")
        if (time.perf_counter() - t0) / 60 >= args.max_minutes:
            break
    bar.close()
    collector.shutdown()
    if not curve or curve[-1]["env_steps"] != env_steps:
        log_point(env_steps)
    minutes = (time.perf_counter() - t0) / 60
    cpu = (time.process_time() - c0) / 60
    command = "python examples/train_torchrl.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    meta.update({"env": env_cfg, "reward": reward.__dict__, "env_steps": env_steps,
                 "minutes": round(minutes, 2), "cpu_minutes": round(cpu, 2),
                 "command": command})
    if args.init is not None:
        meta.update({"init": str(args.init), "init_env_steps": offset,
                     "critic_warmup": args.critic_warmup})
    ckpt = save_checkpoint(args.out / "policy.pt", actor, meta)
    final = evaluate(eval_task, f"torchrl:{ckpt}", args.eval_episodes, overrides=eval_over)
    run = {**meta, "settings": {k: (str(v) if isinstance(v, Path) else v)
                                for k, v in vars(args).items()},
           "curve": curve, "final": final}
    (args.out / "run.json").write_text(json.dumps(run, indent=1) + "\n")
    print(json.dumps({"saved": str(ckpt), "env_steps": env_steps, "minutes": round(minutes, 1),
                      "cpu_minutes": round(cpu, 1), "success_rate": final["success_rate"],
                      "rms_e_d": final["rms_e_d"]}))
    return 0


def _transform_for(venv: Any, fields: list[str] | None, obs_norm: dict[str, Any] | None) -> Any:
    """The policy's input transform for an evaluation env (the training env's settings)."""
    from formation_env.integrations.features import policy_transform

    return policy_transform("raw", venv, obs_norm, fields)


if __name__ == "__main__":
    raise SystemExit(main())
