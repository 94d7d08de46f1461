"""Learned policies against every expert, on the same seeds, profiles and start poses.

``python -m baselines.compare --model examples/models/ppo_follower.zip`` runs the Table 3.2
experiment of :mod:`baselines.controllers` (five followers in ``table3_1``, 400-step
warm-up, then the profiles, leader communicated, noise on) for each expert *and* each
learned model, and writes:

* ``compare.md``: the Table 3.2-style RMS table (mean ± std over seeds) with the learned
  policies as extra rows, and the ratio learned / best expert per metric;
* ``compare.csv``: the same numbers, one row per (policy, profile);
* ``errors_<policy>.png`` etc. (the plots of :mod:`baselines.controller_plots`) and
  ``compare_e_d.png``: RMS e_d per profile, learned beside the experts;
* ``side_by_side.gif``: world 0 under the best expert (left) and the first learned
  policy (right), same seed, same noise.

Every policy runs all its (profile, seed) worlds in one vector env seeded like the
experts' (world ``w`` gets ``base_seed + w``), so the comparison is paired. The metric
code is :func:`baselines.controllers.metrics` and :func:`~baselines.controllers.summarize`.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines.controllers import (
    COLUMNS,
    CONTROLLERS,
    OFFSET_ROW,
    PROFILES,
    ExperimentConfig,
    Results,
    Run,
    metrics,
    run_controller,
    summarize,
)

__all__ = [
    "Comparison",
    "best_expert",
    "compare",
    "main",
    "make_policy_env",
    "markdown",
    "run_policy",
]

#: Metrics whose learned/best-expert ratio the table reports.
RATIO_METRICS: tuple[str, ...] = ("e_d", "e_beta", "e_theta", "e_p")


def make_policy_env(cfg: ExperimentConfig, estimator: str | None = None) -> Any:
    """The experiment's vector env (``cfg.num_worlds`` worlds), optionally with an estimator."""
    import formation_env

    env: Any = formation_env.vector_env(num_envs=cfg.num_worlds, **cfg.env_kwargs())
    if estimator is not None:
        from estimators.wrappers import VectorLeaderStateEstimator

        env = VectorLeaderStateEstimator(env, filter=estimator)
    return env


def run_policy(
    name: str,
    policy: Any,
    cfg: ExperimentConfig,
    env: Any | None = None,
    progress: Any = None,
) -> Run:
    """Run any batched policy on every (profile, seed) world of ``cfg``.

    The same loop as :func:`baselines.controllers.run_controller`, for a policy object
    instead of an expert name.

    Args:
        name: Row label.
        policy: ``act_batch(obs (B, A, D), done=None) -> (B, A, 2)`` and ``reset()``.
        cfg: The experiment.
        env: The vector env (default :func:`make_policy_env`); its worlds must be
            ``cfg.num_worlds``.
        progress: A tqdm-like bar advanced once per step, or None.

    Returns:
        The recorded :class:`baselines.controllers.Run`.

    Raises:
        ValueError: ``env`` has another number of worlds than ``cfg``.
    """
    t0 = time.perf_counter()
    env = make_policy_env(cfg) if env is None else env
    if env.num_envs != cfg.num_worlds:
        raise ValueError(f"env must have {cfg.num_worlds} worlds (P·S), got {env.num_envs}")
    policy.reset()
    total = cfg.warmup_steps + cfg.steps
    W, N = cfg.num_worlds, len(env.config.slots)
    leader = np.empty((total + 1, W, 5))
    pose = np.empty((total + 1, W, N, 3))
    vel = np.empty((total + 1, W, N, 2))
    err = np.empty((total + 1, W, N, 3))

    def record(i: int, info: dict[str, NDArray]) -> None:
        leader[i] = info["leader_state"][:, 0]
        pose[i], vel[i], err[i] = info["pose"], info["velocity"], info["formation_error"]

    obs, info = env.reset(seed=cfg.base_seed)
    record(0, info)
    for i in range(1, total + 1):  # bounded: warm-up + profile steps
        obs, _, _, _, info = env.step(policy.act_batch(obs))
        if info["done"].any():
            raise RuntimeError(f"world reset inside the run at step {i}")
        record(i, info)
        if progress is not None:
            progress.update(1)
    return Run(
        controller=name,
        time=(np.arange(total + 1) - cfg.warmup_steps) * cfg.dt,
        leader=leader,
        pose=pose,
        vel=vel,
        err=err,
        slots=np.asarray(env.config.slots, dtype=float),
        seconds=time.perf_counter() - t0,
    )


class Comparison(Results):
    """:class:`baselines.controllers.Results` plus which rows are learned."""

    learned: tuple[str, ...] = ()


def best_expert(res: Results, profile: str = "avg", metric: str = "e_d") -> str:
    """The expert row with the smallest mean ``metric`` on ``profile`` (origin rows only)."""
    learned = set(getattr(res, "learned", ()))
    rows = [r for r in res.summary if r not in learned and r != OFFSET_ROW]
    if not rows:
        raise ValueError("the results hold no expert rows")
    return min(rows, key=lambda r: res.summary[r][profile][metric][0])


def compare(
    models: Sequence[str | Path],
    cfg: ExperimentConfig,
    *,
    progress: bool = True,
) -> Comparison:
    """Run every expert of ``cfg`` and every model on the same worlds.

    Args:
        models: Paths of SB3 ``.zip`` models, each with its ``.json`` metadata.
        cfg: The experiment (its ``controllers`` are the experts compared).
        progress: Show a tqdm bar on stderr.

    Returns:
        The :class:`Comparison`; learned rows are named after the model files' stems.
    """
    from tqdm import tqdm

    from formation_env.sb3 import SB3Policy, load_metadata

    t0 = time.perf_counter()
    runs: dict[str, Run] = {}
    per_follower: dict[str, dict[str, NDArray]] = {}
    learned: list[str] = []
    steps = cfg.warmup_steps + cfg.steps
    with tqdm(
        total=(len(cfg.controllers) + len(models)) * steps,
        desc="compare",
        unit="step",
        disable=not progress,
        mininterval=0.5,
        file=sys.stderr,
    ) as bar:
        for name in cfg.controllers:
            bar.set_postfix_str(name)
            runs[name] = run_controller(name, cfg, bar)
            per_follower[name] = metrics(runs[name], cfg)
            if runs[name].offset is not None:  # static_fl, also at its offset point
                per_follower[OFFSET_ROW] = metrics(runs[name], cfg, at_offset=True)
        for path in models:
            meta = load_metadata(path)
            env = make_policy_env(cfg, meta.get("estimator"))
            policy = SB3Policy.load(path, env)
            label = Path(path).stem
            if label in runs:
                label = f"learned:{label}"
            bar.set_postfix_str(label)
            runs[label] = run_policy(label, policy, cfg, env, bar)
            per_follower[label] = metrics(runs[label], cfg)
            learned.append(label)
    summary = {row: summarize(m) for row, m in per_follower.items()}
    res = Comparison(cfg, runs, per_follower, summary, time.perf_counter() - t0)
    res.learned = tuple(learned)
    return res


def _sections(cfg: ExperimentConfig) -> list[tuple[str, str]]:
    return [(str(p), name) for p, name in enumerate(cfg.profiles)] + [("avg", "average")]


def markdown(res: Comparison) -> str:
    """Markdown: per profile and the average, every row, then learned/best-expert ratios."""
    cfg = res.config
    cols = [(k, h, d) for k, h, d in COLUMNS]
    lines: list[str] = []
    for key, title in _sections(cfg):
        best = best_expert(res, key)
        lines += [
            f"#### {title} (best expert by e_d: {best})",
            "",
            "| policy | " + " | ".join(h for _, h, _ in cols) + " |",
            "|" + "---|" * (len(cols) + 1),
        ]
        for row, by_profile in res.summary.items():
            s = by_profile[key]
            cells = [
                f"{s[k][0]:.{d}f}" if cfg.seeds == 1 else f"{s[k][0]:.{d}f} ± {s[k][1]:.{d}f}"
                for k, _, d in cols
            ]
            label = f"**{row}** (learned)" if row in res.learned else row
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        for row in res.learned:
            ratios = ", ".join(
                f"{k} {res.summary[row][key][k][0] / max(res.summary[best][key][k][0], 1e-12):.2f}×"
                for k in RATIO_METRICS
            )
            lines.append("")
            lines.append(f"ratio {row} / {best}: {ratios}")
        lines.append("")
    return "\n".join(lines)


def write_csv(res: Comparison, path: Path) -> Path:
    """One row per (policy, profile): mean and std of each metric, learned flag, ratio."""
    cfg = res.config
    keys = [k for k, _, _ in COLUMNS]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "policy",
                "learned",
                "profile",
                "seeds",
                *(f"{k}_{s}" for k in keys for s in ("mean", "std")),
                "e_d_ratio_to_best_expert",
            ]
        )
        for key, name in _sections(cfg):
            best = res.summary[best_expert(res, key)][key]["e_d"][0]
            for row, by_profile in res.summary.items():
                s = by_profile[key]
                w.writerow(
                    [
                        row,
                        row in res.learned,
                        name,
                        cfg.seeds,
                        *(f"{v:.6g}" for k in keys for v in s[k]),
                        f"{s['e_d'][0] / max(best, 1e-12):.4g}",
                    ]
                )
    return path


def plot_e_d(res: Comparison, path: Path) -> Path:
    """Bar chart of RMS e_d (mean ± std over seeds) per profile and policy (log scale)."""
    from baselines.controller_plots import _pyplot

    plt = _pyplot()
    cfg = res.config
    rows = [r for r in res.summary if r != OFFSET_ROW]
    keys = _sections(cfg)
    fig, ax = plt.subplots(figsize=(1.6 + 1.1 * len(keys) * len(rows) / 4, 3.6))
    width = 0.8 / len(rows)
    for j, row in enumerate(rows):
        mean = [res.summary[row][k]["e_d"][0] for k, _ in keys]
        std = [res.summary[row][k]["e_d"][1] for k, _ in keys]
        x = np.arange(len(keys)) + (j - (len(rows) - 1) / 2) * width
        hatch = "//" if row in res.learned else None
        ax.bar(x, mean, width, yerr=std, label=row, hatch=hatch, capsize=2)
    ax.set_xticks(np.arange(len(keys)), [n for _, n in keys])
    ax.set_yscale("log")
    ax.set_ylabel("RMS e_d [m]")
    ax.set_title("RMS distance error, learned (hatched) vs experts")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def side_by_side_gif(
    res: Comparison,
    left: str,
    right_model: str | Path,
    path: Path,
    *,
    steps: int = 300,
    every: int = 3,
) -> Path:
    """GIF of world 0 (profile 0, first seed): expert ``left`` beside the learned model.

    Both run in a one-world env seeded ``base_seed`` with the experiment's config, so
    start poses and noise match; frames start ``steps`` before the end of the run.

    Args:
        res: The comparison (its config).
        left: Expert name.
        right_model: Path of the learned model.
        path: Output GIF.
        steps: Steps drawn (the last ``steps`` of warm-up + profile).
        every: Draw every ``every``-th step.
    """
    import formation_env
    from baselines.controllers import ProfileSchedule
    from controllers import expert_policy
    from formation_env.render import save_gif
    from formation_env.sb3 import SB3Policy, load_metadata

    cfg = res.config
    kw = dict(cfg.env_kwargs())
    kw["leader"] = ProfileSchedule(cfg.profiles[:1], 1)
    envs: list[Any] = []
    policies: list[Any] = []
    for who in ("expert", "learned"):
        env: Any = formation_env.vector_env(num_envs=1, render_mode="rgb_array", **kw)
        if who == "expert":
            policies.append(expert_policy(left, env))
        else:
            est = load_metadata(right_model).get("estimator")
            if est is not None:
                from estimators.wrappers import VectorLeaderStateEstimator

                env = VectorLeaderStateEstimator(env, filter=est)
            policies.append(SB3Policy.load(right_model, env))
        envs.append(env)
    obs = [e.reset(seed=cfg.base_seed)[0] for e in envs]
    for p in policies:
        p.reset()
    total = cfg.warmup_steps + cfg.steps
    frames = []
    for i in range(total):  # bounded
        for k in range(2):
            obs[k] = envs[k].step(policies[k].act_batch(obs[k]))[0]
        if i >= total - steps and i % every == 0:
            frames.append(
                np.concatenate(
                    [
                        _caption(envs[0].render(0), f"expert: {left}"),
                        _caption(envs[1].render(0), f"learned: {Path(right_model).stem}"),
                    ],
                    axis=1,
                )
            )
    for e in envs:
        e.close()
    return save_gif(frames, path, fps=max(1, 10 // every))


def _caption(frame: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    """The frame with a 24-pixel caption bar on top (Pillow's default font)."""
    from PIL import Image, ImageDraw

    bar = Image.new("RGB", (frame.shape[1], 24), (255, 255, 255))
    ImageDraw.Draw(bar).text((8, 6), text, fill=(0, 0, 0))
    return np.concatenate([np.asarray(bar, dtype=np.uint8), frame], axis=0)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m baselines.compare",
        description="Learned SB3 models against every expert on the Table 3.2 experiment "
        "(same seeds, start poses and noise). Writes compare.md/.csv, PNGs and a GIF.",
    )
    p.add_argument("--model", nargs="+", required=True, type=Path, help="SB3 .zip model(s)")
    p.add_argument("--out", type=Path, default=Path("results/compare"), help="output directory")
    p.add_argument("--seeds", type=int, default=3, help="seeds per profile (default: 3)")
    p.add_argument("--steps", type=int, default=600, help="profile steps (default: 600)")
    p.add_argument("--warmup", type=int, default=400, help="warm-up steps (default: 400)")
    p.add_argument("--base-seed", type=int, default=0, help="seed of world 0 (default: 0)")
    p.add_argument(
        "--profiles",
        nargs="+",
        default=list(PROFILES),
        metavar="NAME",
        help=f"leader profiles (default: {' '.join(PROFILES)})",
    )
    p.add_argument(
        "--controllers",
        nargs="+",
        default=list(CONTROLLERS),
        metavar="NAME",
        help="experts compared (default: all)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip PNGs")
    p.add_argument("--no-gif", action="store_true", help="skip the side-by-side GIF")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    for m in args.model:
        if not m.exists():
            _parser().error(f"--model {m} does not exist")
    try:
        cfg = ExperimentConfig(
            controllers=tuple(args.controllers),
            profiles=tuple(args.profiles),
            seeds=args.seeds,
            steps=args.steps,
            warmup_steps=args.warmup,
            base_seed=args.base_seed,
        )
    except ValueError as exc:
        _parser().error(str(exc))
    import torch

    torch.set_num_threads(1)
    res = compare(args.model, cfg, progress=not args.no_progress)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    cmd = " ".join(sys.argv[1:] if argv is None else argv)
    header = (
        f"### Learned vs experts — {len(cfg.profiles)} profile(s) × 5 followers × {cfg.seeds} "
        f"seed(s); warm-up {cfg.warmup_steps} steps, {cfg.steps} profile steps, dt {cfg.dt} s, "
        "noise on, leader communicated; RMS over the profile phase, mean ± std over seeds\n\n"
        f"command: `python -m baselines.compare {cmd}`\n"
    )
    table = markdown(res)
    (out / "compare.md").write_text(header + "\n" + table)
    write_csv(res, out / "compare.csv")
    written = [out / "compare.md", out / "compare.csv"]
    if not args.no_plots:
        from baselines.controller_plots import plot_all

        written += plot_all(res, out)
        written.append(plot_e_d(res, out / "compare_e_d.png"))
    if not args.no_gif:
        best = best_expert(res, "0")
        written.append(side_by_side_gif(res, best, args.model[0], out / "side_by_side.gif"))
    print(header)
    print(table)
    print(f"wrote {len(written)} files to {out} in {res.seconds:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
