"""Fuzz the env and the filters with the property suite's strategies, and count outcomes.

    python benchmarks/fuzz.py                      # 10000 configs, 1000 of each other input
    python benchmarks/fuzz.py --configs 500 --actions 200 --walls 0 --resets 0 --filters 0
    python benchmarks/fuzz.py --seed 3             # another draw of the same spaces

Draws configs (``FormationConfig`` and its sub-configs, built, reset and stepped in the
parallel or the vector env), robots driven into walls, actions dicts, reset seeds and
filter runs from the
hypothesis strategies of ``tests/strategies.py``, the ones
``tests/formation_env/test_properties.py`` asserts on (generation only: no shrinking,
no example database), and prints per input space how many were rejected with a clear
``ValueError``/``TypeError`` naming the field, argument or agent, how many ran clean
(finite observations inside their space, no robot in or through a wall or an obstacle,
definite beliefs), and how many failed otherwise, with the first failures' messages.
Config draws include the costly ones the test suite leaves out (up to 40 followers,
the ``des`` leader and expert). Exits 1 if anything failed.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import Any

from tqdm import tqdm

# tests/ for the strategies, and the repo's packages before it (tests/formation_env and
# tests/estimators, folders without __init__, must not shadow them)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from strategies import PROPERTIES

#: Failure messages kept per input space.
SHOWN = 5


def fuzz(name: str, n: int, seed: int, heavy: bool) -> dict[str, Any]:
    """Run property ``name`` on ``n`` drawn inputs; counts and the first failures."""
    strategy, run = PROPERTIES[name]
    counts = {"error": 0, "ran": 0, "failed": 0}
    failures: list[str] = []
    bar = tqdm(total=n, desc=f"{name:8s}", unit="case", leave=False)

    @hypothesis_seed(seed)
    @settings(
        max_examples=n,
        deadline=None,
        database=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy(heavy=True) if heavy and name == "configs" else strategy())
    def draw(case: Any) -> None:
        try:
            counts[run(case)] += 1
        except Exception as err:  # every failure is counted, none stops the run
            counts["failed"] += 1
            if len(failures) < SHOWN:
                failures.append(f"{type(err).__name__}: {str(err)[:300]} <- {case!r:.300}")
        bar.update(1)
        bar.set_postfix(failed=counts["failed"])

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numpy overflow warnings of the wild inputs
        draw()
    bar.close()
    return {**counts, "failures": failures, "seconds": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Fuzz formation-env's configs, actions, resets and filters with the "
        "property suite's hypothesis strategies; print the outcome counts.",
    )
    parser.add_argument("--configs", type=int, default=10_000, help="configs (default 10000)")
    parser.add_argument(
        "--walls", type=int, default=1000, help="robots driven into walls (default 1000)"
    )
    parser.add_argument("--actions", type=int, default=1000, help="actions dicts (default 1000)")
    parser.add_argument("--resets", type=int, default=1000, help="reset seeds (default 1000)")
    parser.add_argument("--filters", type=int, default=1000, help="filter runs (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed (default 0)")
    parser.add_argument(
        "--light", action="store_true", help="configs as the test suite draws them (cheaper)"
    )
    args = parser.parse_args(argv)
    for flag in PROPERTIES:
        if getattr(args, flag) < 0:
            parser.error(f"--{flag} must be >= 0, got {getattr(args, flag)}")
    rows = {}
    t0 = time.perf_counter()
    for name in PROPERTIES:
        n = getattr(args, name)
        if n:
            rows[name] = fuzz(name, n, args.seed, heavy=not args.light)
    total = time.perf_counter() - t0
    print(f"\nfuzz, seed {args.seed}: {total:.0f} s")
    print("| input | drawn | clear error | ran clean | failed otherwise | time [s] |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in rows.items():
        drawn = r["error"] + r["ran"] + r["failed"]
        print(
            f"| {name} | {drawn} | {r['error']} | {r['ran']} | {r['failed']} | {r['seconds']:.0f} |"
        )
    failed = False
    for name, r in rows.items():
        if r["failures"]:
            failed = True
            print(f"\nfirst failures ({name}):")
            for line in r["failures"]:
                print(f"  - {line}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
