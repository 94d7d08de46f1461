"""Learned policies against every expert, on the same seeds, profiles and start poses.

``python -m baselines.compare --model examples/models/ppo_follower.zip`` runs the Table 3.2
experiment of :mod:`baselines.controllers` (five followers in ``table3_1``, 400-step
warm-up, then the profiles, leader communicated, noise on unless ``--noise-off``) for
each expert *and* each learned model, and writes:

* ``compare.md``: the Table 3.2-style RMS table (mean ± std over seeds) with the learned
  policies as extra rows, and the ratio learned / best expert per metric;
* ``compare.csv``: the same numbers, one row per (policy, profile);
* ``errors_<policy>.png`` etc. (the plots of :mod:`baselines.controller_plots`) and
  ``compare_e_d.png``: RMS e_d per profile, learned beside the experts;
* ``side_by_side.gif``: world 0 under the best expert (left) and the first learned
  policy (right), same seed, same noise.

Every policy runs all its (profile, seed) worlds in one vector env seeded like the
experts' (:func:`baselines.experiment.run_policy`), so the comparison is paired; the
metrics are :func:`baselines.controllers.metrics` and :func:`~baselines.controllers.summarize`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import controllers, report
from baselines.controller_plots import plot_all
from baselines.controllers import COLUMNS, OFFSET_ROW, metrics, run_experts
from baselines.experiment import (
    ExperimentConfig,
    ProfileSchedule,
    Results,
    make_policy_env,
    progress_bar,
    run_policy,
)

__all__ = [
    "best_expert",
    "compare",
    "main",
    "make_policy_env",
    "markdown",
    "run_policy",
    "write_csv",
]

#: Metrics whose learned/best-expert ratio the table reports.
RATIO_METRICS: tuple[str, ...] = ("e_d", "e_beta", "e_theta", "e_p")


def best_expert(res: Results, profile: str = "avg", metric: str = "e_d") -> str:
    """The expert row with the smallest mean ``metric`` on ``profile`` (origin rows only)."""
    rows = [r for r in res.summary if r not in res.learned and r != OFFSET_ROW]
    if not rows:
        raise ValueError("the results hold no expert rows")
    return min(rows, key=lambda r: res.summary[r][profile][metric][0])


def compare(
    models: Sequence[str | Path], cfg: ExperimentConfig, *, progress: bool = True
) -> Results:
    """Run every expert of ``cfg`` and every model on the same worlds.

    Args:
        models: Paths of SB3 ``.zip`` models, each with its ``.json`` metadata.
        cfg: The experiment (its ``controllers`` are the experts compared).
        progress: Show a tqdm bar on stderr.

    Returns:
        The :class:`~baselines.experiment.Results`; learned rows (``learned``) are named
        after the model files' stems.
    """
    from formation_env.integrations.sb3 import SB3Policy, load_metadata

    t0 = time.perf_counter()
    total = (len(cfg.controllers) + len(models)) * cfg.total_steps
    learned: list[str] = []
    with progress_bar(total, "compare", progress) as bar:
        res = run_experts(cfg, bar)
        for path in models:
            env = make_policy_env(cfg, load_metadata(path).get("estimator"))
            policy = SB3Policy.load(path, env)
            label = Path(path).stem
            if label in res.runs:
                label = f"learned:{label}"
            bar.set_postfix_str(label)
            run = run_policy(label, policy, cfg, env, bar)
            res.add(label, metrics(run, cfg), run)
            learned.append(label)
    res.learned = tuple(learned)
    res.seconds = time.perf_counter() - t0
    return res


def _sections(cfg: ExperimentConfig) -> list[tuple[str, str]]:
    return [(key, "average" if key == "avg" else name) for key, name in cfg.sections()]


def markdown(res: Results) -> str:
    """Markdown: per profile and the average, every row, then learned/best-expert ratios."""
    cfg = res.config
    lines: list[str] = []
    for key, title in _sections(cfg):
        best = best_expert(res, key)
        lines += [
            f"#### {title} (best expert by e_d: {best})",
            "",
            *report.table_head(["policy", *(h for _, h, _ in COLUMNS)]),
        ]
        for row, by_profile in res.summary.items():
            cells = [report.cell(by_profile[key][k], d, cfg.seeds) for k, _, d in COLUMNS]
            label = f"**{row}** (learned)" if row in res.learned else row
            lines.append(report.row([label, *cells]))
        for row in res.learned:
            ours, ref = res.summary[row][key], res.summary[best][key]
            ratios = ", ".join(
                f"{k} {ours[k][0] / max(ref[k][0], 1e-12):.2f}×" for k in RATIO_METRICS
            )
            lines += ["", f"ratio {row} / {best}: {ratios}"]
        lines.append("")
    return "\n".join(lines)


def write_csv(res: Results, path: Path) -> Path:
    """One row per (policy, profile): mean and std of each metric, learned flag, ratio."""
    cfg = res.config
    keys = [k for k, _, _ in COLUMNS]
    rows = []
    for key, name in _sections(cfg):
        best = res.summary[best_expert(res, key)][key]["e_d"][0]
        for row, by_profile in res.summary.items():
            s = by_profile[key]
            ratio = f"{s['e_d'][0] / max(best, 1e-12):.4g}"
            rows.append(
                [row, row in res.learned, name, cfg.seeds, *report.summary_values(s, keys), ratio]
            )
    head = [
        "policy",
        "learned",
        "profile",
        "seeds",
        *(f"{k}_{s}" for k in keys for s in ("mean", "std")),
    ]
    return report.write_csv(path, [*head, "e_d_ratio_to_best_expert"], rows)


def plot_e_d(res: Results, path: Path) -> Path:
    """Bar chart of RMS e_d (mean ± std over seeds) per profile and policy (log scale)."""
    plt = report.pyplot()
    rows = [r for r in res.summary if r != OFFSET_ROW]
    keys = _sections(res.config)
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
    res: Results,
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
    from controllers import expert_policy
    from formation_env.gif import save_gif
    from formation_env.integrations.sb3 import SB3Policy, load_metadata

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
                from estimators import VectorLeaderStateEstimator

                env = VectorLeaderStateEstimator(env, filter=est)
            policies.append(SB3Policy.load(right_model, env))
        envs.append(env)
    obs = [e.reset(seed=cfg.base_seed)[0] for e in envs]
    for p in policies:
        p.reset()
    total = cfg.total_steps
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


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = controllers.parser(
        "python -m baselines.compare",
        "Learned SB3 models against every expert on the Table 3.2 experiment (same seeds, "
        "start poses and noise). Writes compare.md/.csv, PNGs and a GIF.",
        Path("results/compare"),
    )
    parser.add_argument("--model", nargs="+", required=True, type=Path, help="SB3 .zip model(s)")
    parser.add_argument("--no-gif", action="store_true", help="skip the side-by-side GIF")
    args = parser.parse_args(argv)
    for m in args.model:
        if not m.exists():
            parser.error(f"--model {m} does not exist")
    t0 = time.perf_counter()
    cfg = controllers.config(parser, args)
    import torch

    torch.set_num_threads(1)
    res = compare(args.model, cfg, progress=not args.no_progress)
    cmd = " ".join(sys.argv[1:] if argv is None else argv)
    header = (
        f"### Learned vs experts — {len(cfg.profiles)} profile(s) × 5 followers × {cfg.seeds} "
        f"seed(s); warm-up {cfg.warmup_steps} steps, {cfg.steps} profile steps, dt {cfg.dt} s, "
        f"noise {controllers.noise_text(cfg)}, leader communicated; RMS over the profile phase, "
        "mean ± std over seeds\n\n"
        f"command: `python -m baselines.compare {cmd}`\n"
    )

    def files(out: Path) -> list[Path]:
        written = [write_csv(res, out / "compare.csv")]
        if not args.no_gif:
            best = best_expert(res, "0")
            written.append(side_by_side_gif(res, best, args.model[0], out / "side_by_side.gif"))
        return written

    def plots(out: Path) -> list[Path]:
        return [*plot_all(res, out), plot_e_d(res, out / "compare_e_d.png")]

    report.publish(
        args,
        "compare.md",
        header,
        markdown(res),
        t0=t0,
        files=files,
        plots=plots,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
