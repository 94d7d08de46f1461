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

Run::

    python examples/bc.py --output examples/models/bc_follower.zip --seed 0
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))

from train_sb3_ppo import env_kwargs, make_model


def collect(
    kwargs: dict[str, Any],
    transform: Any,
    episodes: int,
    seed: int,
    policy: Any = None,
    beta: float = 1.0,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Labelled (features, expert action) pairs from the parallel env.

    Args:
        kwargs: FormationConfig fields (``expert`` is set here).
        transform: The observation transform of the policy.
        episodes: Episodes to run (``max_cycles`` steps each).
        seed: Seed of episode 0 (episode k gets ``seed + k``).
        policy: The clone, ``features (n, F) -> actions (n, 2)``; None: the expert drives.
        beta: Probability per step that the expert drives instead of ``policy``.

    Returns:
        ``(x (n, F), y (n, 2))``.
    """
    import formation_env

    env = formation_env.parallel_env(**{**kwargs, "expert": "blended_hybrid"})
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


def fit_actor(model: Any, x: NDArray, y: NDArray, epochs: int, seed: int) -> float:
    """MSE regression of the policy's mean action onto ``y``; returns the final loss."""
    import torch

    pol = model.policy
    torch.manual_seed(seed)
    params = [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters()]
    params += list(pol.features_extractor.parameters())
    opt = torch.optim.Adam(params, lr=1e-3)
    X, Y = torch.as_tensor(x), torch.as_tensor(np.clip(y, -1.0, 1.0))
    n = len(X)
    loss = torch.tensor(0.0)
    for _ in range(epochs):
        perm = torch.randperm(n)
        for i in range(0, n, 512):
            idx = perm[i : i + 512]
            feat = pol.extract_features(X[idx], pol.pi_features_extractor)
            mean = pol.action_net(pol.mlp_extractor.forward_actor(feat))
            loss = torch.mean((mean - Y[idx]) ** 2)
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


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--output", type=Path, default=Path("examples/models/bc_follower.zip"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=12, help="episodes per DAgger round")
    p.add_argument("--rounds", type=int, default=3, help="DAgger rounds after round 0")
    p.add_argument("--epochs", type=int, default=30, help="actor epochs per round")
    p.add_argument("--max-cycles", type=int, default=500)
    p.add_argument("--leader", default="vc_wc")
    p.add_argument("--log-std", type=float, default=-1.6, help="log std of the saved policy")
    p.add_argument("--no-eval", action="store_true")
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from formation_env.integrations.sb3 import save_metadata

    t0 = time.perf_counter()
    kwargs = env_kwargs(leader=args.leader, max_cycles=args.max_cycles)
    model = make_model(kwargs, seed=args.seed, features="tracking", log_std_init=args.log_std)
    transform = model.get_env().transform

    def clone(x: NDArray) -> NDArray:
        act, _ = model.predict(x, deterministic=True)
        return np.clip(act, -1.0, 1.0)

    x, y = collect(kwargs, transform, args.episodes, args.seed + 1000)
    log: list[dict[str, float]] = []
    for rnd in range(args.rounds + 1):
        loss = fit_actor(model, x, y, args.epochs, args.seed + rnd)
        log.append({"round": rnd, "samples": len(x), "mse": loss})
        print(f"round {rnd}: {len(x)} samples, actor MSE {loss:.2e}", flush=True)
        if rnd < args.rounds:
            xn, yn = collect(
                kwargs, transform, args.episodes, args.seed + 2000 + 100 * rnd, clone, 0.3
            )
            x, y = np.concatenate([x, xn]), np.concatenate([y, yn])
    vloss = fit_critic(model, 2 * args.max_cycles, 10, args.seed)
    print(f"critic MSE {vloss:.3e}", flush=True)
    with torch.no_grad():
        model.policy.log_std.fill_(args.log_std)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(args.output))
    meta = {
        "algo": "PPO",
        "features": "tracking",
        "estimator": None,
        "env": {k: v for k, v in kwargs.items() if k != "reward"},
        "reward": kwargs["reward"].__dict__,
        "command": "python examples/bc.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "bc": log,
        "seconds": time.perf_counter() - t0,
    }
    save_metadata(args.output, meta)
    if not args.no_eval:
        meta["eval_vc_wc"] = {k: list(v) for k, v in evaluate_rms(args.output).items()}
        s = meta["eval_vc_wc"]
        print(f"BC on vc_wc: RMS e_d {s['e_d'][0]:.4f} ± {s['e_d'][1]:.4f} m, "
              f"e_beta {s['e_beta'][0]:.2f} deg, e_theta {s['e_theta'][0]:.2f} deg")
    save_metadata(args.output, meta)
    print(json.dumps({k: meta[k] for k in ("bc", "seconds")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
