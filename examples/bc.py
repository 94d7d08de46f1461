"""Behaviour cloning of an expert from ``infos[agent]["expert_action"]``, and the PPO warm start.

The env labels every step with the expert's action when built with ``expert=NAME``
(here ``blended_hybrid``, the best expert on ``vc_wc``). This script

1. collects labelled follower observations with the PettingZoo ``parallel_env``: round 0
   drives the robots with the expert's own actions, later rounds (DAgger) drive them with
   the current clone while the labels still come from ``infos[agent]["expert_action"]``,
   so the clone learns to recover from its own mistakes;
2. fits the actor of an SB3 ``PPO`` MlpPolicy to the labels (MSE on the Gaussian's mean),
   then fits its critic to discounted returns of the clone's own rollouts in the native
   VecEnv, so a PPO run started from it does not begin with a random critic;
3. saves the PPO model (``--output``, with its ``.json`` metadata): it evaluates like any
   trained model and warm-starts ``examples/train_sb3_ppo.py --init``;
4. measures the clone on the Table 3.2 experiment (vc_wc, 3 seeds; the numbers go into
   the ``.json``); ``baselines.compare`` puts it beside the experts.

``--task NAME`` clones on a benchmark task (:mod:`formation_env.tasks`, its config and
training seeds) instead, on the raw observation (``features="raw"``), all of it or the
fields ``--fields`` names (saved as ``fields`` in the ``.json``), optionally divided by
fixed scales (``--obs-scale``, as in ``examples/train_task_ppo.py``, saved as
``obs_norm``). Each round then runs ``--episodes`` worlds of the vector env side by side
for one task episode, and the expert's controller state is forgotten before every label
(ξ of the dynamic laws restarts from the follower's applied speed, Eq. 3.19), so a label
under the clone's driving is what the expert would command from that state, not from its
own past commands; with the expert driving, ξ already equals the applied speed. On a
task that allows estimators (``keep_measured``), ``--estimator FILTER`` sees the worlds
through ``estimators.VectorLeaderStateEstimator(filter=FILTER)`` (it appends
``leader_estimate``, its variances and, with ``ego_obs``, ``leader_estimate_ego`` and
``slot_estimate_ego``; the raw fields stay as they are) and labels with the expert fed
by that estimate (:func:`collect_worlds` says why); the ``.json`` records the filter as
``estimator``, so ``baselines.benchmark``'s ``sb3:`` policies and
``examples/train_task_ppo.py --init`` wrap the env the same way. The
clone is measured by :func:`baselines.benchmark.evaluate` on the task's training seeds
from ``train_task_ppo.CURVE_SEED`` (``eval_train`` in the ``.json``), and with
``--curve-episodes N`` after every round too (``<output>.curve.csv``, the columns of
``examples/train_task_ppo.py``'s curve, env-steps = labelled world-steps so far; the
``.json``'s ``env_steps`` adds the critic's rollouts). It warm-starts
``examples/train_task_ppo.py --init``, whose curve counts on from that ``env_steps``.

``--format torchrl`` (with ``--task``) clones into the actor of
``examples/train_torchrl.py`` instead (:func:`formation_env.integrations.torchrl.make_actor`,
its ``DEFAULTS`` fields and scales of the task unless ``--fields``/``--obs-scale`` say
otherwise): MSE of the ``TanhNormal``'s deterministic action onto the labels, its scale
fitted to ``exp(--log-std)``, saved by :func:`~formation_env.integrations.torchrl.save_checkpoint`
(``--output`` a ``.pt``), so ``baselines.benchmark`` runs it as ``torchrl:PATH`` and
``train_torchrl.py --init`` warm-starts MAPPO or IPPO from it (that script fits the
critic). With a stateful expert (``des``: its automaton and memories, Sec. 5.3) the
expert keeps its state along each world's own trajectory, whoever drives, and every
world runs the whole ``episode_cycles`` (see :func:`collect_worlds`).

Run::

    python examples/bc.py --output examples/models/bc_follower.zip --seed 0
    python examples/bc.py --task keep --expert blended_hybrid \\
        --fields slot_ego leader_ego velocity slot --output runs/bc_keep.zip
    python examples/bc.py --task keep_measured --estimator ekf --expert blended_hybrid \\
        --fields slot_estimate_ego leader_estimate_ego velocity slot \\
        --output runs/bc_keep_measured.zip
    python examples/bc.py --format torchrl --task obstacles --expert des --episodes 32 \\
        --rounds 0 --epochs 30 --final-lr 1e-4 --output runs/bc_obstacles.pt
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))

from train_sb3_ppo import env_kwargs, make_model

#: Columns of ``<output>.curve.csv``, as ``examples/train_task_ppo.py`` writes them.
CURVE_HEADER = ["env_steps", "timesteps", "minutes", "cpu_minutes", "success_rate", "rms_e_d"]


def append_curve_row(
    path: Path, env_steps: int, n_agents: int, t0: float, c0: float, row: dict[str, Any]
) -> None:
    """Append one :data:`CURVE_HEADER` row to ``path``: the clone's benchmark ``row``
    after ``env_steps`` world-steps, with wall and CPU minutes since ``t0``/``c0``."""
    vals = [env_steps, env_steps * n_agents, round((time.perf_counter() - t0) / 60, 2),
            round((time.process_time() - c0) / 60, 2), row["success_rate"], row["rms_e_d"]]
    with path.open("a", newline="") as fh:
        csv.writer(fh).writerow(vals)


def collect(
    kwargs: dict[str, Any],
    transform: Any,
    episodes: int,
    seed: int,
    policy: Any = None,
    beta: float = 1.0,
    expert: str = "blended_hybrid",
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Labelled (features, expert action) pairs from the parallel env.

    Args:
        kwargs: FormationConfig fields (``expert`` is set here).
        transform: The observation transform of the policy.
        episodes: Episodes to run (``max_cycles`` steps each).
        seed: Seed of episode 0 (episode k gets ``seed + k``).
        policy: The clone, ``features (n, F) -> actions (n, 2)``; None: the expert drives.
        beta: Probability per step that the expert drives instead of ``policy``.
        expert: The expert that labels (a name of ``controllers.EXPERT_NAMES``).

    Returns:
        ``(x (n, F), y (n, 2))``.
    """
    import formation_env

    env = formation_env.parallel_env(**{**kwargs, "expert": expert})
    rng = np.random.default_rng(seed)
    xs: list[NDArray] = []
    ys: list[NDArray] = []
    for k in range(episodes):
        obs, infos = env.reset(seed=seed + k)
        for _ in range(env.config.episode_cycles):  # bounded by the episode length
            agents = list(env.agents)
            rows = np.stack([obs[a] for a in agents])
            x = transform(rows)
            y = np.stack([infos[a]["expert_action"] for a in agents])
            xs.append(x)
            ys.append(y)
            act = y if policy is None or rng.random() < beta else policy(x)
            obs, _, term, trunc, infos = env.step({a: act[i] for i, a in enumerate(agents)})
            if any(term.values()) or any(trunc.values()):
                break
    env.close()
    return np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.float32)


def collect_worlds(
    kwargs: dict[str, Any],
    transform: Any,
    worlds: int,
    seed: int,
    policy: Any = None,
    beta: float = 1.0,
    expert: str = "blended_hybrid",
    estimator: str | None = None,
    *,
    memoryless: bool = True,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Labelled (features, expert action) pairs of ``worlds`` vector-env worlds.

    A memoryless expert (``memoryless=True``, the formation controllers) forgets its
    state before each step (the dynamic extension ξ restarts from the follower's applied
    speed, Eq. 3.19), so the label of the next observation depends on that observation
    only, whoever drove; the round is one episode of every world (it stops at the first
    episode end). A stateful expert (``memoryless=False``: ``des``, whose automaton,
    echo memory and leader tracker are its state, Sec. 5.3) keeps its state along each
    world's own trajectory, so a label is what the expert would command having seen that
    history, whoever drove; every world runs ``episode_cycles`` steps, and a world
    whose episode ends starts its next one (the env restarts the expert there).

    With ``estimator``, the worlds are wrapped in
    ``estimators.VectorLeaderStateEstimator(filter=estimator)``: the policy's rows are
    the wrapped ones (the raw fields plus ``leader_estimate``, its variances and, with
    ``ego_obs``, its egocentric fields), and the label is the expert fed by that same
    estimate (``expert:NAME@FILTER`` of the benchmark), acting on the wrapped row. The
    clone is scored behind that wrapper and sees only the estimate, never the truth,
    so the expert that sees what it sees is the one it can imitate: a label from the
    truth-fed expert would depend on the filter's error, which the inputs do not hold,
    and the fit would average over it (and the expert's own α-β tracker of the raw
    measurement, ``infos["expert_action"]`` of the bare env, is not what either reads).

    Args:
        kwargs: FormationConfig fields (``expert`` is set here).
        transform: The observation transform of the policy, rows (n, D) -> (n, F).
        worlds: Worlds stepped side by side (world b seeded ``seed + b``).
        seed: Seed of world 0.
        policy: The clone, ``features (n, F) -> actions (n, 2)``; None: the expert drives.
        beta: Probability per step that the expert drives every world instead of
            ``policy``.
        expert: The expert that labels (a name of ``controllers.EXPERT_NAMES``).
        estimator: A filter name of ``estimators.FILTERS`` whose wrapper the worlds are
            seen through, or None for the bare env (a memoryless expert only).
        memoryless: Whether the expert's state is reset before every label (above).

    Raises:
        ValueError: ``estimator`` with a stateful expert (``memoryless=False``).

    Returns:
        ``(x (n, F), y (n, 2))``, n = steps × worlds × followers (in that order).
    """
    import formation_env

    if estimator is not None and not memoryless:
        raise ValueError(
            f"estimator={estimator!r} needs a memoryless expert (memoryless=True); the "
            f"stateful {expert!r} is labelled on the bare env only"
        )
    if estimator is None:
        env = formation_env.vector_env(worlds, **{**kwargs, "expert": expert})
        labeller = None
    else:
        from controllers import expert_policy
        from estimators.wrappers import VectorLeaderStateEstimator

        env = VectorLeaderStateEstimator(formation_env.vector_env(worlds, **kwargs), estimator)
        labeller = expert_policy(expert, env)  # the expert fed by the same estimate
    rng = np.random.default_rng(seed)
    xs: list[NDArray] = []
    ys: list[NDArray] = []
    obs, infos = env.reset(seed=seed)
    shape = obs.shape[:2]
    for _ in range(env.config.episode_cycles):  # one episode of every world
        x = transform(obs.reshape(-1, obs.shape[-1]))
        if labeller is None:
            y = infos["expert_action"].reshape(-1, 2)
        else:
            labeller.controller.reset()  # the label from this observation alone
            y = labeller.act_batch(obs).reshape(-1, 2)
        xs.append(x)
        ys.append(y)
        act = y if policy is None or rng.random() < beta else policy(x)
        if labeller is None and memoryless:
            env.expert.controller.reset()  # the next label from the next observation alone
        obs, _, term, trunc, infos = env.step(np.asarray(act).reshape(*shape, 2))
        if memoryless and (term.any() or trunc.any()):  # auto-reset: a new episode next
            break
    env.close()
    return np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.float32)


def fit_actor(
    model: Any, x: NDArray, y: NDArray, epochs: int, seed: int, final_lr: float | None = None
) -> float:
    """MSE regression of the policy's mean action onto ``y``; returns the final loss.

    The learning rate is 1e-3; with ``final_lr`` it falls along a cosine from 1e-3 at
    the first epoch to ``final_lr`` at the last.
    """
    import torch

    pol = model.policy
    torch.manual_seed(seed)
    params = [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters()]
    params += list(pol.features_extractor.parameters())
    X, Y = torch.as_tensor(x), torch.as_tensor(np.clip(y, -1.0, 1.0))

    def loss_of(idx: Any) -> Any:
        feat = pol.extract_features(X[idx], pol.pi_features_extractor)
        mean = pol.action_net(pol.mlp_extractor.forward_actor(feat))
        return torch.mean((mean - Y[idx]) ** 2)

    return _regress(params, loss_of, len(X), epochs, 512, final_lr)


def fit_torchrl_actor(
    actor: Any,
    x: NDArray,
    y: NDArray,
    epochs: int,
    seed: int,
    final_lr: float | None = None,
    scale: float = 0.2,
) -> float:
    """:func:`fit_actor` for a TorchRL actor of
    :func:`formation_env.integrations.torchrl.make_actor`: MSE of its deterministic
    action (the ``TanhNormal``'s, what the benchmark runs) onto ``y``, plus MSE of its
    ``scale`` output onto ``scale`` (the exploration a fine-tune starts from); returns
    the final action MSE.

    Args:
        actor: The actor (N followers, F inputs, shared parameters).
        x: Features, shape (n, F), n a multiple of N (rows of one world-step together,
            as :func:`collect_worlds` returns them).
        y: Expert actions, shape (n, 2) in [-1, 1].
        epochs: Passes over the data (minibatches of about 512 rows).
        seed: Torch seed of the minibatch order.
        final_lr: As :func:`fit_actor`.
        scale: Target of the Gaussian's scale before the tanh [-].
    """
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from formation_env.integrations.torchrl import GROUP

    torch.manual_seed(seed)
    N = int(actor.module[0].module[0].n_agents)  # the MultiAgentMLP's followers
    if len(x) % N:
        raise ValueError(f"x must hold a multiple of {N} rows (whole world-steps), got {len(x)}")
    X = torch.as_tensor(x).reshape(-1, N, x.shape[-1])
    Y = torch.as_tensor(np.clip(y, -1.0, 1.0)).reshape(-1, N, 2)
    out = [0.0]

    def loss_of(idx: Any) -> Any:
        td = TensorDict({(GROUP, "observation"): X[idx]}, batch_size=[len(idx)])
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = actor(td)
        mse = torch.mean((td[GROUP, "action"] - Y[idx]) ** 2)
        out[0] = float(mse.item())
        return mse + torch.mean((td[GROUP, "scale"] - scale) ** 2)

    _regress(list(actor.parameters()), loss_of, len(X), epochs, max(1, 512 // N), final_lr)
    return out[0]


def _regress(
    params: list[Any], loss_of: Any, n: int, epochs: int, batch: int, final_lr: float | None
) -> float:
    """Adam (lr 1e-3, cosine to ``final_lr`` when given) on ``loss_of(indices)`` over
    ``epochs`` shuffled passes of ``n`` samples in minibatches of ``batch``; returns the
    last minibatch's loss."""
    import math

    import torch

    opt = torch.optim.Adam(params, lr=1e-3)
    loss = torch.tensor(0.0)
    for epoch in range(epochs):
        if final_lr is not None:
            c = 0.5 * (1.0 + math.cos(math.pi * epoch / max(epochs - 1, 1)))
            for group in opt.param_groups:
                group["lr"] = final_lr + (1e-3 - final_lr) * c
        perm = torch.randperm(n)
        for i in range(0, n, batch):
            idx = perm[i : i + batch]
            loss = loss_of(idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.item())


def fit_critic(model: Any, steps: int, epochs: int, seed: int) -> float:
    """Fit the value net to discounted returns of the policy's own rollouts.

    Rolls ``steps`` vector steps in the model's env with the stochastic policy; returns
    are bootstrapped with zero after the rollout, so only the first half of the rollout
    (where the discounted tail is negligible) is used as targets.
    """
    import torch

    venv, pol, gamma = model.get_env(), model.policy, model.gamma
    venv.seed(seed)
    obs = venv.reset()
    xs, rs, ds = [], [], []
    for _ in range(steps):
        act, _ = model.predict(obs, deterministic=False)
        xs.append(obs)
        obs, r, d, _ = venv.step(act)
        rs.append(r)
        ds.append(d)
    R = np.zeros_like(rs[0])
    ret = []
    for r, d in zip(reversed(rs), reversed(ds)):
        R = r + gamma * R * (1.0 - d)
        ret.append(R)
    ret.reverse()
    keep = steps // 2
    X = torch.as_tensor(np.concatenate(xs[:keep]))
    Y = torch.as_tensor(np.concatenate(ret[:keep]).astype(np.float32))
    params = [*pol.mlp_extractor.value_net.parameters(), *pol.value_net.parameters()]
    opt = torch.optim.Adam(params, lr=1e-3)
    loss = torch.tensor(0.0)
    for _ in range(epochs):
        perm = torch.randperm(len(X))
        for i in range(0, len(X), 1024):
            idx = perm[i : i + 1024]
            v = pol.predict_values(X[idx]).squeeze(-1)
            loss = torch.mean((v - Y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.item())


def evaluate_rms(model_path: Path, seeds: int = 3) -> dict[str, tuple[float, float]]:
    """Table 3.2 metrics of a saved model on vc_wc (mean, std over seeds)."""
    from baselines.compare import make_policy_env, run_policy
    from baselines.controllers import ExperimentConfig, metrics, summarize
    from formation_env.integrations.sb3 import SB3Policy

    cfg = ExperimentConfig(controllers=("blended_hybrid",), profiles=("vc_wc",), seeds=seeds)
    env = make_policy_env(cfg)
    run = run_policy("bc", SB3Policy.load(model_path, env), cfg, env)
    return summarize(metrics(run, cfg))["avg"]


def score_task(task: Any, policy: Any, episodes: int) -> dict[str, Any]:
    """The benchmark row of ``policy`` on ``episodes`` of ``task``'s training seeds from
    ``train_task_ppo.CURVE_SEED`` (the learning curves' episodes): a saved model's spec
    (``"sb3:PATH"``, ``"torchrl:PATH"``) or a model in memory, an SB3 model or a TorchRL
    actor (a torch module), on raw features cut and scaled as its file would say, seen
    through the estimator wrapper it names (or None): ``(model, obs_norm, fields,
    estimator)``."""
    from train_task_ppo import CURVE_SEED

    from baselines.benchmark import evaluate
    from baselines.policies import Policy
    from formation_env.integrations.features import policy_transform

    if isinstance(policy, str):
        return evaluate(task, policy, episodes, CURVE_SEED, split="train")
    model, obs_norm, fields, estimator = policy

    def make(env: Any, seed: int) -> tuple[Any, Policy]:
        import torch

        if estimator is not None:
            from estimators.wrappers import VectorLeaderStateEstimator

            env = VectorLeaderStateEstimator(env, filter=estimator)
        if isinstance(model, torch.nn.Module):
            from formation_env.integrations.torchrl import TorchRLPolicy as Wrap
        else:
            from formation_env.integrations.sb3 import SB3Policy as Wrap
        pol = Wrap(model, policy_transform("raw", env, obs_norm, fields))
        return env, Policy("bc", pol.act_batch)

    return evaluate(task, make, episodes, CURVE_SEED, split="train", label="bc")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--output", type=Path, default=Path("examples/models/bc_follower.zip"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=12,
                   help="episodes per DAgger round (with --task: worlds side by side)")
    p.add_argument("--rounds", type=int, default=3, help="DAgger rounds after round 0")
    p.add_argument("--epochs", type=int, default=30, help="actor epochs per round")
    p.add_argument("--final-lr", type=float, default=None,
                   help="actor learning rate at a round's last epoch (cosine from 1e-3; "
                        "default: 1e-3 throughout)")
    p.add_argument("--max-cycles", type=int, default=None,
                   help="episode length (default: 500, with --task the task's)")
    p.add_argument("--leader", default=None, help="leader profile (default vc_wc; not with --task)")
    p.add_argument("--task", default=None,
                   help="clone on this task of formation_env.tasks, raw observation")
    p.add_argument("--fields", nargs="+", default=None, metavar="FIELD",
                   help="with --task: the observation fields the policy sees, obs_layout "
                        "names ('name' or 'name[i:j]'; default: all)")
    p.add_argument("--obs-scale", nargs="+", default=None, metavar="FIELD=S",
                   help="with --fields: divide a field by S (one, or one per element, "
                        "comma-separated), clip to ±10")
    p.add_argument("--expert", default="blended_hybrid", help="the expert that labels")
    p.add_argument("--estimator", default=None, metavar="FILTER",
                   help="with --task: see the task through the estimator wrapper of this "
                        "filter (estimators.VectorLeaderStateEstimator), labels from the "
                        "expert fed by it (expert:NAME@FILTER)")
    p.add_argument("--net", type=int, nargs="+", default=[64, 64],
                   help="hidden layer sizes of the policy and value MLPs")
    p.add_argument("--curve-episodes", type=int, default=0,
                   help="with --task: score the clone after every round on this many "
                        "training-seed episodes (<output>.curve.csv; 0: no curve)")
    p.add_argument("--eval-episodes", type=int, default=8,
                   help="with --task: training-seed episodes of the final measurement")
    p.add_argument("--log-std", type=float, default=-1.6, help="log std of the saved policy")
    p.add_argument("--format", choices=["sb3", "torchrl"], default="sb3",
                   help="torchrl (with --task): save a TorchRL actor checkpoint (.pt) that "
                        "examples/train_torchrl.py --init warm-starts")
    p.add_argument("--init-scale", type=float, default=0.4,
                   help="torchrl: the actor's init_scale (as train_torchrl.py's)")
    p.add_argument("--no-eval", action="store_true")
    args = p.parse_args(argv)
    if args.format == "torchrl":
        return _main_torchrl(p, args, argv)
    if args.task is None and (args.fields or args.obs_scale):
        p.error("--fields and --obs-scale need --task (they select raw observation fields)")
    if args.task is not None and args.leader is not None:
        p.error("--leader is the task's with --task")
    if args.obs_scale and not args.fields:
        p.error("--obs-scale needs --fields")
    if args.estimator is not None and args.task is None:
        p.error("--estimator needs --task (the task says whether estimator wrappers are allowed)")

    import torch

    torch.set_num_threads(1)
    from formation_env.integrations.sb3 import save_metadata

    t0, c0 = time.perf_counter(), time.process_time()
    task, fixed = None, None
    if args.task is None:
        max_cycles = 500 if args.max_cycles is None else args.max_cycles
        kwargs = env_kwargs(leader=args.leader or "vc_wc", max_cycles=max_cycles)
        features = "tracking"
    else:
        from train_task_ppo import parse_task, scale_norm

        task = parse_task(p, args.task, args.estimator)
        kwargs = {**task.env_config(), "reward": env_kwargs()["reward"]}  # the training reward
        if args.max_cycles is not None:
            kwargs["max_cycles"] = args.max_cycles
        max_cycles, features = kwargs["max_cycles"], "raw"
        if args.obs_scale:
            from formation_env.integrations.sb3 import FieldSelection
            from formation_env.vector import FormationVectorEnv

            probe: Any = FormationVectorEnv(1, **kwargs)
            if args.estimator:
                from estimators.wrappers import VectorLeaderStateEstimator

                probe = VectorLeaderStateEstimator(probe, filter=args.estimator)
            try:
                sel = FieldSelection.for_env(args.fields, probe)
                fixed = scale_norm(args.obs_scale, sel.fields, sel.sizes)
            except ValueError as exc:
                p.error(str(exc))
    try:
        model = make_model(kwargs, seed=args.seed, features=features, fields=args.fields,
                           obs_norm=fixed, estimator=args.estimator,
                           log_std_init=args.log_std, net=tuple(args.net))
    except ValueError as exc:
        p.error(str(exc))
    transform = model.get_env().transform

    def clone(x: NDArray) -> NDArray:
        act, _ = model.predict(x, deterministic=True)
        return np.clip(act, -1.0, 1.0)

    def labelled(seed: int, policy: Any = None, beta: float = 1.0) -> tuple[NDArray, NDArray]:
        if task is None:
            return collect(kwargs, transform, args.episodes, seed, policy, beta, args.expert)
        return collect_worlds(kwargs, transform, args.episodes, seed, policy, beta, args.expert,
                              args.estimator)

    curve_path = Path(str(args.output) + ".curve.csv")
    if task is not None and args.curve_episodes > 0:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        with curve_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(CURVE_HEADER)

    def curve(env_steps: int) -> None:
        """One row of the learning curve: the clone now on the curve episodes."""
        if task is None or args.curve_episodes < 1:
            return
        row = score_task(task, (model, fixed, args.fields, args.estimator), args.curve_episodes)
        append_curve_row(curve_path, env_steps, n_agents, t0, c0, row)

    n_agents = model.get_env().A
    x, y = labelled(args.seed + 1000)
    log: list[dict[str, float]] = []
    for rnd in range(args.rounds + 1):
        loss = fit_actor(model, x, y, args.epochs, args.seed + rnd, args.final_lr)
        log.append({"round": rnd, "samples": len(x), "mse": loss})
        print(f"round {rnd}: {len(x)} samples, actor MSE {loss:.2e}", flush=True)
        curve(len(x) // n_agents)
        if rnd < args.rounds:
            xn, yn = labelled(args.seed + 2000 + 100 * rnd, clone, 0.3)
            x, y = np.concatenate([x, xn]), np.concatenate([y, yn])
    vloss = fit_critic(model, 2 * max_cycles, 10, args.seed)
    print(f"critic MSE {vloss:.3e}", flush=True)
    # world-steps: the labelled ones, then the critic's rollouts (every world of its env)
    env_steps = len(x) // n_agents + 2 * max_cycles * model.get_env().B
    with torch.no_grad():
        model.policy.log_std.fill_(args.log_std)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(args.output))
    meta: dict[str, Any] = {
        "algo": "PPO",
        "features": features,
        "estimator": args.estimator,
        "env": {k: v for k, v in kwargs.items() if k != "reward"},
        "reward": kwargs["reward"].__dict__,
        "command": "python examples/bc.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "bc": log,
        "seconds": time.perf_counter() - t0,
    }
    if task is not None:
        meta.update({"task": task.id, "fields": args.fields, "obs_norm": fixed,
                     "expert": args.expert, "net": list(args.net), "env_steps": env_steps,
                     "cpu_seconds": round(time.process_time() - c0, 1)})
    save_metadata(args.output, meta)
    if not args.no_eval and task is None:
        meta["eval_vc_wc"] = {k: list(v) for k, v in evaluate_rms(args.output).items()}
        s = meta["eval_vc_wc"]
        print(f"BC on vc_wc: RMS e_d {s['e_d'][0]:.4f} ± {s['e_d'][1]:.4f} m, "
              f"e_beta {s['e_beta'][0]:.2f} deg, e_theta {s['e_theta'][0]:.2f} deg")
    elif not args.no_eval and task is not None:
        meta["eval_train"] = score_task(task, f"sb3:{args.output}", args.eval_episodes)
        s = meta["eval_train"]
        print(f"BC on {task.name} (training seeds): success {s['success_rate']:.2f}, "
              f"RMS e_d {s['rms_e_d']:.4f} m, contacts {s['collisions_per_episode']:.2f}")
    save_metadata(args.output, meta)
    print(json.dumps({k: meta[k] for k in ("bc", "seconds")}, indent=1))
    return 0


def _main_torchrl(p: argparse.ArgumentParser, args: argparse.Namespace,
                  argv: list[str] | None) -> int:
    """``--format torchrl``: DAgger into the TorchRL actor of ``examples/train_torchrl.py``
    (fields and scales by default that script's :data:`train_torchrl.DEFAULTS` of the
    task), saved by :func:`formation_env.integrations.torchrl.save_checkpoint`."""
    if args.task is None:
        p.error("--format torchrl needs --task")
    if args.leader is not None:
        p.error("--leader is the task's with --task")
    if args.estimator is not None:
        p.error("--estimator is not supported with --format torchrl (the bare env only)")
    if args.output.suffix != ".pt":
        p.error(f"--format torchrl writes a .pt checkpoint; --output must end in .pt, "
                f"got {str(args.output)!r}")
    import torch
    from train_task_ppo import scale_norm
    from train_torchrl import task_inputs

    from controllers.expert import EXPERTS
    from formation_env.integrations.features import policy_transform
    from formation_env.integrations.sb3 import FieldSelection
    from formation_env.integrations.torchrl import make_actor, save_checkpoint
    from formation_env.vector import FormationVectorEnv

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    t0, c0 = time.perf_counter(), time.process_time()
    task, fields, scales = task_inputs(p, args.task, args.fields, args.obs_scale)
    kwargs = {**task.env_config(), "reward": env_kwargs()["reward"]}
    if args.max_cycles is not None:
        kwargs["max_cycles"] = args.max_cycles
    try:
        venv = FormationVectorEnv(1, **kwargs)
        fixed = None
        if scales:
            sel = FieldSelection.for_env(fields, venv)
            fixed = scale_norm(scales, sel.fields, sel.sizes)
        transform = policy_transform("raw", venv, fixed, fields)
    except ValueError as exc:
        p.error(str(exc))
    N, F = int(venv.num_agents), int(transform.space.shape[0])
    actor = make_actor(N, F, args.net, share_params=True, init_scale=args.init_scale)
    memoryless = args.expert in EXPERTS  # the formation controllers; des keeps its state

    def clone(x: NDArray) -> NDArray:
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        X = torch.as_tensor(x).reshape(-1, N, F)
        td = TensorDict({("followers", "observation"): X}, batch_size=X.shape[:1])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            act = actor(td)["followers", "action"]
        return act.reshape(-1, 2).numpy()

    def labelled(seed: int, policy: Any = None, beta: float = 1.0) -> tuple[NDArray, NDArray]:
        return collect_worlds(kwargs, transform, args.episodes, seed, policy, beta, args.expert,
                              memoryless=memoryless)

    curve_path = Path(str(args.output) + ".curve.csv")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    if args.curve_episodes > 0:
        with curve_path.open("w", newline="") as fh:
            csv.writer(fh).writerow(CURVE_HEADER)
    x, y = labelled(args.seed + 1000)
    log: list[dict[str, float]] = []
    scale = float(np.exp(args.log_std))
    for rnd in range(args.rounds + 1):
        loss = fit_torchrl_actor(actor, x, y, args.epochs, args.seed + rnd, args.final_lr, scale)
        log.append({"round": rnd, "samples": len(x), "mse": loss})
        print(f"round {rnd}: {len(x)} samples, actor MSE {loss:.2e}", flush=True)
        if args.curve_episodes > 0:
            row = score_task(task, (actor, fixed, fields, None), args.curve_episodes)
            append_curve_row(curve_path, len(x) // N, N, t0, c0, row)
        if rnd < args.rounds:
            xn, yn = labelled(args.seed + 2000 + 100 * rnd, clone, 0.3)
            x, y = np.concatenate([x, xn]), np.concatenate([y, yn])
    meta: dict[str, Any] = {
        "algo": "bc", "task": task.id, "n_agents": N, "n_inputs": F, "net": list(args.net),
        "share_params": True, "fields": list(fields or []) or None, "obs_norm": fixed,
        "estimator": None, "init_scale": args.init_scale, "expert": args.expert,
        "env": {k: v for k, v in kwargs.items() if k != "reward"}, "bc": log,
        "env_steps": len(x) // N, "minutes": round((time.perf_counter() - t0) / 60, 2),
        "cpu_minutes": round((time.process_time() - c0) / 60, 2),
        "command": "python examples/bc.py " + " ".join(sys.argv[1:] if argv is None else argv),
    }
    ckpt = save_checkpoint(args.output, actor, meta)
    if not args.no_eval:
        meta["eval_train"] = s = score_task(task, f"torchrl:{ckpt}", args.eval_episodes)
        save_checkpoint(args.output, actor, meta)
        print(f"BC on {task.name} (training seeds): success {s['success_rate']:.2f}, "
              f"RMS e_d {s['rms_e_d']:.4f} m, contacts {s['collisions_per_episode']:.2f}")
    print(json.dumps({"saved": str(ckpt), "bc": log, "env_steps": meta["env_steps"],
                      "cpu_minutes": meta["cpu_minutes"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
