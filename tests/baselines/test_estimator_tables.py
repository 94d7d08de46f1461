"""The goal check and the ranking of Tables 4.1–4.4, on summaries made by hand."""

from __future__ import annotations

import numpy as np

from baselines.estimator_tables import GOAL_COLS, RANKED, THESIS_KALMAN, goal_check, ranking
from baselines.estimators import EstimationConfig
from baselines.experiment import Results
from baselines.thesis import TABLES4, TABLES4_COLUMNS, TABLES4_PROFILES


def _results(ours: dict[str, dict[str, tuple[float, ...]]], cfg=None) -> Results:
    """An estimation table holding only summaries: ``ours[filter][profile | "avg"]``."""
    cfg = cfg or EstimationConfig(formation=False)
    keys = [(str(i), p) for i, p in enumerate(cfg.profiles)] + [("avg", "avg")]
    summary = {
        f: {key: {c: (val, 0.0) for c, val in zip(GOAL_COLS, by_key[tkey])} for key, tkey in keys}
        for f, by_key in ours.items()
    }
    return Results(cfg, summary=summary)


def _best_thesis(col: str) -> np.ndarray:
    return np.min([TABLES4[col][f] for f in THESIS_KALMAN], axis=0)


def test_goal_check_counts_every_cell() -> None:
    # ours: half the thesis's best in v and d on every profile and the average, twice it
    # elsewhere -> 2 cells won per row, 12 of 30
    scale = np.array([0.5, 2.0, 0.5, 2.0, 2.0])
    ukf = {c: tuple(_best_thesis(c) * scale) for c in TABLES4_COLUMNS}
    worse = {c: tuple(_best_thesis(c) * 3.0) for c in TABLES4_COLUMNS}
    lines = goal_check(_results({"ukf": ukf, "cdkf": worse}), "thesis")
    text = "\n".join(lines)
    assert "(ukf, cdkf)" in text  # only the sigma-point filters present
    for col in TABLES4_COLUMNS:
        row = next(r for r in lines if r.startswith(f"| {col} |"))
        assert row == f"| {col} | **0.50** | 2.00 | **0.50** | 2.00 | 2.00 | 2/5 |"
    assert "| **all cells** |  |  |  |  |  | **12/30** |" in lines


def test_goal_check_compares_the_imm_on_vd_wd() -> None:
    best = {c: tuple(_best_thesis(c)) for c in TABLES4_COLUMNS}
    imm = {c: tuple(_best_thesis(c) * np.array([0.5, 1.0, 4.0, 4.0, 4.0])) for c in TABLES4_COLUMNS}
    lines = goal_check(_results({"ukf": best, "imm": imm}), "tuned")
    for label in ("best sigma-point", "best thesis"):
        assert f"| vd_wd: IMM / {label} | **0.50** | **1.00** | 4.00 | 4.00 | 4.00 | 2/5 |" in lines


def test_goal_check_skips_the_average_of_other_profiles() -> None:
    cfg = EstimationConfig(profiles=("vc_wc", "vd_wd"), formation=False)
    ours = {"vc_wc": _best_thesis("vc_wc"), "vd_wd": _best_thesis("vd_wd"), "avg": (1.0,) * 5}
    res = _results({"ukf": ours}, cfg)
    lines = goal_check(res, "thesis")
    assert not any(r.startswith("| avg |") for r in lines)
    assert "| **all cells** |  |  |  |  |  | **10/10** |" in lines  # equal counts as matched
    assert ranking(res, "thesis") == []  # averages over other profiles do not rank


def test_ranking_same_order_and_reversed() -> None:
    same = {f: {c: TABLES4[c][f] for c in TABLES4_COLUMNS} for f in RANKED}
    lines = ranking(_results(same), "thesis")
    rows = [r for r in lines if r.startswith("| ") and not r.startswith("| metric")]
    assert len(rows) == 5
    for r in rows:
        _, theirs, ours, ok = (c.strip() for c in r.strip("|").split("|"))
        assert theirs == ours and ok == "yes", r
    # thesis v: UKF 0.0312 ≈ EKF 0.0313 ≈ CDKF 0.03132 < SPPF 0.04178 (ties within 1 %)
    assert "| v | UKF ≈ EKF ≈ CDKF < SPPF |" in "\n".join(lines)
    # SPPF best and the rest tied: opposite to the thesis's SPPF-last
    flipped = {
        f: {c: tuple(np.full(5, 0.5 if f == "sppf" else 1.0)) for c in TABLES4_COLUMNS}
        for f in RANKED
    }
    rows = [r for r in ranking(_results(flipped), "thesis") if r.startswith("| v |")]
    assert rows[0].endswith("| no |") and "| SPPF < " in rows[0]
    assert TABLES4_PROFILES == EstimationConfig().profiles
