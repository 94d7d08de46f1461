"""The thesis's Tables 4.1–4.4 as transcribed, and the goal check / ranking built on them."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.estimators import (
    PROFILES,
    RANKED,
    THESIS_COLUMNS,
    THESIS_KALMAN,
    THESIS_TABLES,
    ExperimentConfig,
    Results,
    goal_check,
    ranking,
)

COLS = ("v", "w", "d", "beta", "theta")


def test_every_table_has_every_cell() -> None:
    assert tuple(THESIS_TABLES) == THESIS_COLUMNS == (*PROFILES, "avg")
    for col in THESIS_COLUMNS:
        assert set(THESIS_TABLES[col]) == {"ekf", "ukf", "cdkf", "sppf"}
        for vals in THESIS_TABLES[col].values():
            assert len(vals) == 5 and all(v > 0 for v in vals)


@pytest.mark.parametrize("name", ["ekf", "ukf", "cdkf", "sppf"])
def test_printed_average_is_the_mean_of_the_profiles(name: str) -> None:
    # a transcription check: the thesis's Average_error column is the mean of its five
    # profiles (EKF rounded to 3 digits: β 0.15 vs 0.14952, the worst, 0.34 %)
    per = np.array([THESIS_TABLES[p][name] for p in PROFILES])
    np.testing.assert_allclose(per.mean(axis=0), THESIS_TABLES["avg"][name], rtol=4e-3)


def test_spec_rows_agree() -> None:
    # SPEC §7 quotes the EKF's vc_wc and vd_wd rows and every average, rounded
    spec = {
        ("vc_wc", "ekf"): (9.1e-3, 5.1e-4, 0.033, 0.017, 6.3e-3),
        ("vd_wd", "ekf"): (0.0604, 6.2e-3, 0.179, 0.307, 0.217),
        ("avg", "ukf"): (0.0312, 3.0e-3, 0.0914, 0.147, 0.106),
        ("avg", "cdkf"): (0.0313, 3.0e-3, 0.0949, 0.149, 0.107),
        ("avg", "sppf"): (0.0418, 3.4e-3, 0.1192, 0.195, 0.135),
    }
    for (col, f), vals in spec.items():
        np.testing.assert_allclose(THESIS_TABLES[col][f], vals, rtol=0.02)


def _results(ours: dict[str, dict[str, tuple[float, ...]]]) -> Results:
    """Results holding only summaries: ``ours[filter][profile | "avg"] = (v, ω, d, β, θ)``."""
    summary = {
        f: {
            key: {c: (val, 0.0) for c, val in zip(COLS, by_key[tkey])}
            for key, tkey in [(str(i), p) for i, p in enumerate(PROFILES)] + [("avg", "avg")]
        }
        for f, by_key in ours.items()
    }
    res = Results(ExperimentConfig(formation=False), recording=None)  # type: ignore[arg-type]
    res.est_summary["thesis"] = summary
    return res


def _best_thesis(col: str) -> np.ndarray:
    return np.min([THESIS_TABLES[col][f] for f in THESIS_KALMAN], axis=0)


def test_goal_check_counts_every_cell() -> None:
    # ours: half the thesis's best in v and d on every profile and the average, twice it
    # elsewhere -> 2 cells won per row, 12 of 30
    scale = np.array([0.5, 2.0, 0.5, 2.0, 2.0])
    ukf = {c: tuple(_best_thesis(c) * scale) for c in THESIS_COLUMNS}
    worse = {c: tuple(_best_thesis(c) * 3.0) for c in THESIS_COLUMNS}
    lines = goal_check(_results({"ukf": ukf, "cdkf": worse}), "thesis")
    text = "\n".join(lines)
    assert "(ukf, cdkf)" in text  # only the sigma-point filters present
    for col in THESIS_COLUMNS:
        row = next(r for r in lines if r.startswith(f"| {col} |"))
        assert row == f"| {col} | **0.50** | 2.00 | **0.50** | 2.00 | 2.00 | 2/5 |"
    assert "| **all cells** |  |  |  |  |  | **12/30** |" in lines


def test_goal_check_skips_the_average_of_other_profiles() -> None:
    res = _results({"ukf": {c: tuple(_best_thesis(c)) for c in THESIS_COLUMNS}})
    res.config = ExperimentConfig(profiles=("vc_wc", "vd_wd"), formation=False)
    res.est_summary["thesis"] = {
        "ukf": {
            "0": dict(zip(COLS, ((v, 0.0) for v in _best_thesis("vc_wc")), strict=True)),
            "1": dict(zip(COLS, ((v, 0.0) for v in _best_thesis("vd_wd")), strict=True)),
            "avg": dict(zip(COLS, ((1.0, 0.0),) * 5, strict=True)),
        }
    }
    lines = goal_check(res, "thesis")
    assert not any(r.startswith("| avg |") for r in lines)
    assert "| **all cells** |  |  |  |  |  | **10/10** |" in lines  # equal counts as matched
    assert ranking(res, "thesis") == []  # averages over other profiles do not rank


def test_ranking_same_order_and_reversed() -> None:
    same = {f: {c: THESIS_TABLES[c][f] for c in THESIS_COLUMNS} for f in RANKED}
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
        f: {c: tuple(np.full(5, 0.5 if f == "sppf" else 1.0)) for c in THESIS_COLUMNS}
        for f in RANKED
    }
    rows = [r for r in ranking(_results(flipped), "thesis") if r.startswith("| v |")]
    assert rows[0].endswith("| no |") and "| SPPF < " in rows[0]
