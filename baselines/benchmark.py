"""The benchmark: every task × policy on the tasks' fixed evaluation seeds, one table.

::

    python -m baselines.benchmark --tasks keep navigate --policies random expert:des \\
        sb3:examples/models/ppo_keep_raw.zip --episodes 20 --seed-base 1000000 --out results/bench

Episode i of a task is seeded ``seed_base + i`` (default: the task's first evaluation
seed, :data:`formation_env.tasks.EVAL_SEEDS`); every policy sees the same episodes.
On a fixed map the episodes run as the worlds of one vector env, each world for its
first episode only; a procedural task (``office_random``) runs one env per episode
(its layout). Tasks, success definitions and metrics: :mod:`formation_env.tasks`.
Policies: :mod:`baselines.policies`.

Writes ``DIR/results.json`` (a list of rows: ``task``, ``version``, ``policy``,
``episodes``, ``seed_base``, ``success_rate``, ``rms_e_d`` [m], ``rms_e_beta`` [rad],
``collisions_per_episode``, ``time_to_success`` [s] (null when no episode succeeded),
``rms_vdot`` [m/s²], ``seconds``, ``command``), ``DIR/results.md`` (a table per task)
and ``DIR/results.png`` (success and RMS e_d per task and policy). ``--merge`` keeps
the rows of ``DIR/results.json`` that this run does not redo (same task and policy),
so one task's rows can be re-run alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from baselines import report
from baselines.experiment import progress_bar
from baselines.policies import Policy, make_policy, parse_spec
from formation_env.tasks import TASKS, Task, get_task

__all__ = ["ROW_KEYS", "evaluate", "main", "markdown", "plot", "shorten"]

#: Keys of every results row, in order.
ROW_KEYS = (
    "task",
    "version",
    "policy",
    "episodes",
    "seed_base",
    "success_rate",
    "rms_e_d",
    "rms_e_beta",
    "collisions_per_episode",
    "time_to_success",
    "rms_vdot",
    "seconds",
    "command",
)
_MAX_WORLDS = 64  # worlds per vector env; more episodes run in chunks


@dataclasses.dataclass
class _Tally:
    """What one world's episode accumulates, step by step (arrays over worlds)."""

    B: int
    N: int

    def __post_init__(self) -> None:
        B, N = self.B, self.N
        self.live = np.ones(B, dtype=bool)  # still in its first episode
        self.sq_d = np.zeros(B)
        self.sq_beta = np.zeros(B)
        self.sq_slot = np.zeros((B, N))
        self.sq_vdot = np.zeros(B)
        self.scored = np.zeros(B)
        self.first_in = np.zeros(B, dtype=np.int64)  # first step all within hold_tol (0: not yet)
        self.steps = np.zeros(B, dtype=np.int64)
        self.arrived = np.zeros(B, dtype=bool)
        self.collisions = np.zeros(B)


def _run_chunk(
    task: Task,
    make: Callable[[Any, int], tuple[Any, Policy]],
    seeds: range,
    overrides: dict[str, Any],
    bar: Any,
) -> _Tally:
    """Run episodes ``seeds`` (consecutive) of one env config; one world each."""
    from formation_env.vector import FormationVectorEnv

    cfg = {**task.env_config(seeds.start if task.procedural else None), **overrides}
    B = len(seeds)
    base = FormationVectorEnv(B, **cfg)
    env, policy = make(base, seeds.start)
    dt, limit = base.config.dt, base.config.episode_cycles
    N = base.sim.N
    t = _Tally(B, N)
    obs, infos = env.reset(seed=seeds.start)
    v_prev = infos["velocity"][:, -N:, 0].copy()
    done = None
    for k in range(1, limit + 1):  # every world's first episode ends by `limit`
        obs, _, _, _, infos = env.step(policy.act(obs, done))
        done = infos["done"]
        live = t.live
        err = infos["formation_error"][:, -N:]
        v = infos["velocity"][:, -N:, 0]
        scored = live & (k > task.score_from)
        t.sq_d += np.where(scored, np.sum(err[..., 0] ** 2, axis=1), 0.0)
        t.sq_beta += np.where(scored, np.sum(err[..., 1] ** 2, axis=1), 0.0)
        t.sq_slot += np.where(scored[:, None], infos["slot_error"][:, -N:] ** 2, 0.0)
        t.sq_vdot += np.where(scored, np.sum(((v - v_prev) / dt) ** 2, axis=1), 0.0)
        t.scored += scored
        inside = np.all(infos["slot_error"][:, -N:] <= task.hold_tol, axis=1)
        t.first_in = np.where(live & inside & (t.first_in == 0), k, t.first_in)
        ended = live & done
        t.steps[ended] = k
        t.arrived |= ended & infos["team_arrived"]
        t.collisions = np.where(ended, infos["robot_collisions"].sum(axis=1), t.collisions)
        t.live = live & ~done
        # a world that reset starts its next episode: its v_prev is that episode's
        v_prev = v.copy()
        bar.update(1)
        if not t.live.any():
            bar.update(limit - k)
            break
    env.close()
    return t


def shorten(task: Task, max_cycles: int) -> tuple[Task, dict[str, Any]]:
    """A task cut to ``max_cycles`` steps per episode, for smoke tests: its warm-up and
    scoring start scale with it. Returns the task and its config overrides."""
    full = int(task.config.get("max_cycles") or _default_cycles(task))
    scale = max_cycles / full
    warm = int(task.config.get("warmup_steps", 0) * scale)
    short = dataclasses.replace(task, score_from=int(task.score_from * scale))
    over: dict[str, Any] = {"max_cycles": max_cycles}
    if "warmup_steps" in task.config:
        over["warmup_steps"] = warm
    return short, over


def _default_cycles(task: Task) -> int:
    from formation_env.config import FormationConfig

    return FormationConfig(**task.env_config(task.eval_seeds.start)).episode_cycles


def evaluate(
    task: Task,
    policy: str | Callable[[Any, int], tuple[Any, Policy]],
    episodes: int,
    seed_base: int | None = None,
    *,
    overrides: dict[str, Any] | None = None,
    progress: bool = False,
    split: str = "eval",
    label: str | None = None,
) -> dict[str, Any]:
    """One results row: a policy on ``episodes`` evaluation episodes of ``task``.

    Args:
        task: The task.
        policy: A policy spec (:mod:`baselines.policies`), or a factory
            ``(vector env, seed) -> (env to step, Policy)`` (a policy in memory, e.g.
            one being trained).
        episodes: Episodes, seeded ``seed_base + i``.
        seed_base: First seed (default: the split's first); every seed must be one of
            the split's.
        overrides: FormationConfig fields on top of the task's (smoke tests).
        progress: Show a tqdm bar.
        split: ``"eval"`` (the benchmark) or ``"train"``.
        label: The row's ``policy`` (default: the spec).

    Raises:
        ValueError: seeds outside the split, or an unknown policy.
    """
    if isinstance(policy, str):
        spec = given = policy
        parse_spec(given)  # fail before any env is built

        def make(env: Any, seed: int) -> tuple[Any, Policy]:
            return make_policy(given, env, seed=seed)  # the spec, whatever the label
    else:
        spec, make = label or getattr(policy, "__name__", "policy"), policy
    spec = label or spec
    seeds = task.seeds(split, episodes, seed_base)
    over = dict(overrides or {})
    t0 = time.perf_counter()
    tallies: list[_Tally] = []
    chunks: list[range] = (
        [range(s, s + 1) for s in seeds]
        if task.procedural
        else [seeds[i : i + _MAX_WORLDS] for i in range(0, len(seeds), _MAX_WORLDS)]
    )
    probe_cfg = {**task.env_config(seeds.start if task.procedural else None), **over}
    from formation_env.config import FormationConfig

    probe = FormationConfig(**probe_cfg)
    total = probe.episode_cycles * len(chunks)
    with progress_bar(total, f"{task.name} {spec}", progress) as bar:
        for chunk in chunks:
            tallies.append(_run_chunk(task, make, chunk, over, bar))
    seconds = time.perf_counter() - t0
    return _row(task, spec, seeds, tallies, probe.dt, seconds)


def _row(
    task: Task, spec: str, seeds: range, tallies: list[_Tally], dt: float, seconds: float
) -> dict[str, Any]:
    def cat(name: str) -> NDArray:
        return np.concatenate([getattr(t, name) for t in tallies])

    N = tallies[0].N
    scored = np.maximum(cat("scored"), 1)
    rms_d = np.sqrt(cat("sq_d") / (scored * N))
    rms_beta = np.sqrt(cat("sq_beta") / (scored * N))
    rms_vdot = np.sqrt(cat("sq_vdot") / (scored * N))
    no_contact = cat("collisions") == 0
    if task.success == "hold":
        rms_slot = np.sqrt(cat("sq_slot") / scored[:, None])
        success = no_contact & np.all(rms_slot <= task.hold_tol, axis=1) & (cat("scored") > 0)
        when = cat("first_in")  # the first step with every follower within hold_tol
    else:
        success = cat("arrived")
        when = cat("steps")
    return {
        "task": task.name,
        "version": task.version,
        "policy": spec,
        "episodes": len(seeds),
        "seed_base": seeds.start,
        "success_rate": float(np.mean(success)),
        "rms_e_d": float(np.mean(rms_d)),
        "rms_e_beta": float(np.mean(rms_beta)),
        "collisions_per_episode": float(np.mean(cat("collisions"))),
        "time_to_success": float(np.mean(when[success]) * dt) if success.any() else None,
        "rms_vdot": float(np.mean(rms_vdot)),
        "seconds": round(seconds, 1),
    }


# ---------------------------------------------------------------------- report
def _num(x: float | None, digits: int) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """A table per task: success, RMS e_d, e_β, contacts, time to success, RMS v̇."""
    out: list[str] = []
    for name in dict.fromkeys(r["task"] for r in rows):
        mine = [r for r in rows if r["task"] == name]
        task = TASKS.get(name)
        title = f"### {name}-v{mine[0]['version']}"
        out += [title, "", task.description if task else "", ""]
        out += report.table_head(
            ["policy", "success", "RMS e_d [m]", "RMS e_β [°]", "contacts / ep.",
             "time to success [s]", "RMS v̇ [m/s²]", "episodes"]
        )
        for r in mine:
            out.append(report.row([
                f"`{r['policy']}`",
                f"{r['success_rate']:.2f}",
                _num(r["rms_e_d"], 4),
                _num(math.degrees(r["rms_e_beta"]), 2),
                _num(r["collisions_per_episode"], 2),
                _num(r["time_to_success"], 1),
                _num(r["rms_vdot"], 3),
                f"{r['episodes']} (seeds {r['seed_base']}+)",
            ]))
        out.append("")
    return "\n".join(out)


def plot(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Success rate and RMS e_d of every row, grouped by task."""
    plt = report.pyplot()
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    fig, axes = plt.subplots(2, len(tasks), figsize=(3.2 * len(tasks) + 1, 6), squeeze=False)
    for j, name in enumerate(tasks):
        mine = [r for r in rows if r["task"] == name]
        labels = [r["policy"].split("/")[-1][:18] for r in mine]
        x = np.arange(len(mine))
        axes[0, j].bar(x, [r["success_rate"] for r in mine], color="tab:green")
        axes[0, j].set_ylim(0, 1.05)
        axes[0, j].set_title(name)
        axes[1, j].bar(x, [r["rms_e_d"] for r in mine], color="tab:blue")
        axes[1, j].set_yscale("log")
        for ax in axes[:, j]:
            ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
    axes[0, 0].set_ylabel("success rate")
    axes[1, 0].set_ylabel("RMS e_d [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m baselines.benchmark",
        description="Evaluate policies on the named tasks (formation_env.tasks).",
    )
    p.add_argument("--tasks", nargs="+", required=True, metavar="TASK",
                   help=f"task names ({', '.join(TASKS)})")
    p.add_argument("--policies", nargs="+", required=True, metavar="SPEC",
                   help="random | expert:NAME[@FILTER] | sb3:PATH | torchrl:PATH | "
                   "shielded:SPEC | MODULE:CALLABLE")
    p.add_argument("--episodes", type=int, default=20, help="episodes per task and policy")
    p.add_argument("--seed-base", type=int, default=None,
                   help="seed of episode 0 (default: the task's first evaluation seed)")
    p.add_argument("--out", type=Path, default=Path("results/benchmark"))
    p.add_argument("--merge", action="store_true",
                   help="keep the rows of OUT/results.json that this run does not redo")
    p.add_argument("--max-cycles", type=int, default=None,
                   help="cut every episode to this many steps (smoke tests; not the benchmark)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    p = _parser()
    args = p.parse_args(argv)
    try:
        tasks = [get_task(t) for t in args.tasks]
        for spec in args.policies:
            parse_spec(spec)
    except ValueError as exc:
        p.error(str(exc))
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_cycles is not None and args.max_cycles < 2:
        p.error(f"--max-cycles must be >= 2, got {args.max_cycles}")
    words = list(sys.argv[1:] if argv is None else argv)
    command = "python -m baselines.benchmark " + shlex.join(words)
    rows: list[dict[str, Any]] = []
    for task in tasks:
        over: dict[str, Any] = {}
        if args.max_cycles is not None:
            task, over = shorten(task, args.max_cycles)
        for spec in args.policies:
            try:
                row = evaluate(task, spec, args.episodes, args.seed_base, overrides=over,
                               progress=not args.no_progress)
            except ValueError as exc:
                p.error(str(exc))
            row["command"] = command
            rows.append(row)
            print(json.dumps({k: row[k] for k in ROW_KEYS if k != "command"}), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "results.json"
    if args.merge and path.exists():
        redo = {(r["task"], r["policy"]) for r in rows}
        old = [r for r in json.loads(path.read_text()) if (r["task"], r["policy"]) not in redo]
        rows = _ordered(old + rows)
    path.write_text(json.dumps(rows, indent=1) + "\n")
    (args.out / "results.md").write_text(markdown(rows))
    written = [path, args.out / "results.md"]
    if not args.no_plots:
        written.append(plot(rows, args.out / "results.png"))
    print(markdown(rows))
    print("wrote " + ", ".join(str(w) for w in written))
    return 0


def _ordered(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows in task order (the tasks' table), policies in the order they came."""
    order = {name: i for i, name in enumerate(TASKS)}
    return sorted(rows, key=lambda r: order.get(r["task"], len(order)))


if __name__ == "__main__":
    raise SystemExit(main())
