"""What every runner of :mod:`baselines` shares to show its results: cells, Markdown
tables, CSV files, matplotlib, the command line and the closing report.

* :func:`cell`, :func:`row`, :func:`table_head`: Markdown table pieces, mean ± std over
  seeds (the mean alone for one seed, "–" for a metric that is not defined).
* :func:`write_csv`, :func:`summary_values`, :func:`follower_rows`: CSV files of
  :class:`~baselines.experiment.Results` (``%.6g``).
* :func:`experiment_parser`, :func:`config_from_args`: the options every runner takes
  (``--out --quick --seeds --steps --warmup --base-seed --profiles --no-plots
  --no-progress``) and the config they make.
* :func:`publish`: write the Markdown file, the CSVs and the plots, then print the
  tables, the files and the elapsed time.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from baselines.experiment import ExperimentConfig

__all__ = [
    "add_names",
    "cell",
    "config_from_args",
    "experiment_parser",
    "follower_rows",
    "publish",
    "pyplot",
    "row",
    "summary_values",
    "table_head",
    "write_csv",
]

C = TypeVar("C", bound=ExperimentConfig)


# ------------------------------------------------------------------ Markdown
def cell(ms: tuple[float, float], digits: int, seeds: int, *, sci: bool = False) -> str:
    """``"mean ± std"`` (``"mean"`` for one seed) at ``digits`` decimals; "–" for NaN.

    ``sci``: scientific notation with ``digits - 2`` decimals (at least 1).
    """
    mean, std = ms
    if not np.isfinite(mean):
        return "–"
    fmt = f".{max(digits - 2, 1)}e" if sci else f".{digits}f"
    return f"{mean:{fmt}}" if seeds == 1 else f"{mean:{fmt}} ± {std:{fmt}}"


def row(cells: Iterable[str]) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(cells) + " |"


def table_head(head: Sequence[str]) -> list[str]:
    """A Markdown table's header row and separator."""
    return [row(head), "|" + "---|" * len(head)]


# ---------------------------------------------------------------------- CSV
def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV file of a header and rows; returns ``path``."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


def summary_values(s: Mapping[str, tuple[float, float]], keys: Iterable[str]) -> list[str]:
    """``mean, std`` of each metric (NaN where the row lacks it), ``%.6g``."""
    return [f"{v:.6g}" for k in keys for v in s.get(k, (np.nan, np.nan))]


def follower_rows(
    cfg: ExperimentConfig, per_follower: Mapping[str, Mapping[str, Any]], keys: Sequence[str]
) -> Iterator[list[Any]]:
    """``[row, profile, seed, follower, *metrics]`` per row, world and follower.

    Args:
        cfg: The experiment (profile names, seeds).
        per_follower: ``{row: {metric: (P, S, N)}}``; a metric a row lacks is "".
        keys: The metric columns.
    """
    for name, m in per_follower.items():
        P, S, N = next(iter(m.values())).shape
        for p in range(P):
            for k in range(S):
                for f in range(N):
                    vals = [f"{m[key][p, k, f]:.6g}" if key in m else "" for key in keys]
                    yield [name, cfg.profiles[p], cfg.base_seed + p * S + k, f, *vals]


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ImportError("the plots need matplotlib: pip install matplotlib") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ------------------------------------------------------------- command line
def experiment_parser(
    prog: str,
    description: str,
    defaults: ExperimentConfig,
    *,
    out: Path,
    quick: str | None,
) -> argparse.ArgumentParser:
    """The options every runner takes, their defaults read from ``defaults``.

    Args:
        prog: Program name.
        description: What the runner does.
        defaults: The runner's default experiment.
        out: Default output directory.
        quick: Help text of ``--quick`` (what it runs), or None for no ``--quick``.
    """
    d = defaults
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--out", type=Path, default=out, help="output directory (default: %(default)s)")
    if quick is not None:
        p.add_argument("--quick", action="store_true", help=quick)
    p.add_argument("--seeds", type=int, help=f"seeds per profile (default: {d.seeds})")
    p.add_argument(
        "--steps",
        type=int,
        help=f"steps of each profile after the warm-up (default: {d.steps} = "
        f"{d.steps * d.dt:g} s at dt {d.dt:g} s)",
    )
    p.add_argument(
        "--warmup",
        type=int,
        dest="warmup_steps",
        metavar="WARMUP",
        help=f"warm-up steps at v=0.3 m/s, omega=0.05 rad/s (default: {d.warmup_steps} = "
        f"{d.warmup_steps * d.dt:g} s)",
    )
    p.add_argument(
        "--base-seed",
        type=int,
        default=d.base_seed,
        help="seed of world 0; world p*S+k gets base+p*S+k (default: %(default)s)",
    )
    add_names(p, "--profiles", d.profiles, "leader profiles after the warm-up")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return p


def add_names(
    parser: argparse.ArgumentParser,
    flag: str,
    default: Sequence[str],
    what: str,
    metavar: str = "NAME",
) -> None:
    """Add an option taking one or more names, ``default`` listed in its help."""
    parser.add_argument(
        flag,
        nargs="+",
        default=list(default),
        metavar=metavar,
        help=f"{what} (default: {' '.join(default)})",
    )


def config_from_args(
    parser: argparse.ArgumentParser,
    args: argparse.Namespace,
    cls: type[C],
    quick: Mapping[str, int],
    **fields: Any,
) -> C:
    """The runner's config: ``--profiles``, ``--base-seed``, ``fields``, then the sizes.

    The sizes are ``--quick``'s (with ``--quick``), then those given, which win.

    Args:
        parser: Its parser (a bad value exits through ``parser.error``, status 2).
        args: The parsed options.
        cls: The config class.
        quick: Sizes of ``--quick`` by field (``seeds``, ``steps``, ``warmup_steps`` …);
            every key is also an option whose value, when given, wins.
        **fields: The runner's other config fields.
    """
    sizes = {"seeds", "steps", "warmup_steps", *quick}
    chosen = {k: getattr(args, k) for k in sizes if getattr(args, k, None) is not None}
    sized: dict[str, Any] = {**(quick if getattr(args, "quick", False) else {}), **chosen}
    try:
        return cls(profiles=tuple(args.profiles), base_seed=args.base_seed, **fields, **sized)
    except ValueError as exc:
        parser.error(str(exc))


# --------------------------------------------------------------- the report
def publish(
    args: argparse.Namespace,
    name: str,
    header: str,
    body: str,
    *,
    t0: float,
    files: Callable[[Path], Sequence[Path]],
    plots: Callable[[Path], Sequence[Path]],
) -> None:
    """Write ``args.out/name`` (``header``, a blank line, ``body``), the files and the plots.

    Then print the header, the body, what was written and the elapsed time since ``t0``
    (``perf_counter``), split into runs + files and plots, with the load average.

    Args:
        args: The parsed options (``out``; ``no_plots`` skips the plots).
        name: File name of the Markdown report.
        header: Its heading paragraph.
        body: Its tables.
        t0: Start of the run [s], ``time.perf_counter()``.
        files: Writes the other files into a directory; returns their paths.
        plots: Writes the plots into a directory; returns their paths.
    """
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    md = out / name
    md.write_text(header + "\n" + body)
    written = [*files(out), md]
    t_sim = time.perf_counter() - t0
    pngs = [] if args.no_plots else plots(out)
    elapsed = time.perf_counter() - t0
    print(header)
    print(body)
    print(
        "wrote " + ", ".join(str(p) for p in written) + (f" and {len(pngs)} PNGs" if pngs else "")
    )
    print(
        f"elapsed {elapsed:.1f} s (runs + metrics {t_sim:.1f} s, plots {elapsed - t_sim:.1f} s; "
        f"1-min load average {load:.2f} on {os.cpu_count()} CPUs)"
    )
