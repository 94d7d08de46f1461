"""Evaluate a trained follower policy beside every expert on the same seeded worlds.

::

    python examples/evaluate.py --model examples/models/ppo_follower.zip [--profiles vc_wc]
        [--seeds 3] [--out results/evaluate] [--plots] [--gif]

Loads the SB3 model and its ``.json`` metadata (features, estimator), runs it and every
expert of :data:`baselines.controllers.CONTROLLERS` on the Table 3.2 experiment
(``table3_1``, 400-step warm-up, then each profile for 600 steps, leader communicated,
noise on; world ``w`` seeded ``base_seed + w`` for everyone), and prints the RMS table
with the learned rows (mean ± std over seeds) and the ratio learned / best expert.
This is :mod:`baselines.compare` with lighter defaults (one profile, no PNGs, no GIF);
``python -m baselines.compare`` gives the full comparison.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", type=Path, required=True, help="SB3 .zip (with its .json)")
    p.add_argument("--profiles", nargs="+", default=["vc_wc"], metavar="NAME")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--warmup", type=int, default=400)
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("results/evaluate"))
    p.add_argument("--plots", action="store_true", help="write the PNG plots")
    p.add_argument("--gif", action="store_true", help="write the side-by-side GIF")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from baselines.compare import main as compare_main

    forwarded = [
        "--model", str(args.model),
        "--profiles", *args.profiles,
        "--seeds", str(args.seeds),
        "--steps", str(args.steps),
        "--warmup", str(args.warmup),
        "--base-seed", str(args.base_seed),
        "--out", str(args.out),
    ]
    forwarded += [] if args.plots else ["--no-plots"]
    forwarded += [] if args.gif else ["--no-gif"]
    forwarded += ["--no-progress"] if args.no_progress else []
    return compare_main(forwarded)


if __name__ == "__main__":
    raise SystemExit(main())
