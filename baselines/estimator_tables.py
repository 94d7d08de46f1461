"""The tables of :mod:`baselines.estimators` (Tables 4.1–4.4): Markdown and CSV.

Per noise preset, the tuned one first (the filters are judged there: it is the
estimator wrappers' default), then the thesis's:

* **Estimation RMS** per profile and the average, every filter and the raw measurement,
  beside the thesis's (:data:`baselines.thesis.TABLES4`), with NEES and cost.
* **Goal check**: every cell (profile or average × v, ω, d, β, θ) of the best of our
  sigma-point filters (:data:`SIGMA_POINT`) over the best of the thesis's EKF, UKF and
  CDKF in that cell, and the cells won; the IMM on ``vd_wd``.
* **Ranking**: the thesis's order of EKF, UKF, CDKF, SPPF by average RMS beside ours
  (ties within :data:`RANK_TIE`).
* **Predicted σ** (:data:`SIGMA_TABLE_FILTERS`): the RMS over the profile
  phase of the filter's √P_ii for v, ω, θ and √(P_xx + P_yy) for the position, beside its
  RMS error. A consistent filter has RMS ≈ σ (NEES ≈ 5), so where it is consistent σ is
  the accuracy the stated noise allows that filter: the yardstick for the thesis's
  smallest numbers (e.g. ``vc_wc`` θ 5.7e-3 rad from 5° measurements).
* **Thesis evidence** (thesis noise only, :func:`thesis_evidence`): the thesis's
  ``vc_wc`` values over the σ its own noise allows a consistent filter.
* **Formation RMS** of the expert fed by each filter (with ``formation``).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from baselines import report
from baselines.experiment import ExperimentConfig, Results
from baselines.thesis import TABLES4, TABLES4_PROFILES

if TYPE_CHECKING:
    from baselines.estimators import FilterBench

__all__ = [
    "EST_COLUMNS",
    "FORM_COLUMNS",
    "MEAS_ROW",
    "RANKED",
    "SIGMA_METRICS",
    "SIGMA_POINT",
    "THESIS_KALMAN",
    "TRUTH_ROW",
    "goal_check",
    "markdown",
    "ranking",
    "sigma_table",
    "thesis_evidence",
    "write_csv",
]

MEAS_ROW = "measurement"
TRUTH_ROW = "communicated truth"
#: Estimation metrics: key, header, digits.
EST_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("v", "v [m/s]", 4),
    ("w", "ω [rad/s]", 5),
    ("d", "d [m]", 4),
    ("beta", "β [rad]", 4),
    ("theta", "θ [rad]", 4),
    ("pos", "pos [m]", 4),
)
EST_METRICS: tuple[str, ...] = tuple(c[0] for c in EST_COLUMNS)
#: The filter's own σ beside its error (RMS over the profile phase of √P_ii; ``sd_pos``
#: of √(P_xx + P_yy)): key, the error metric it predicts.
SIGMA_METRICS: tuple[tuple[str, str], ...] = (
    ("sd_v", "v"),
    ("sd_w", "w"),
    ("sd_theta", "theta"),
    ("sd_pos", "pos"),
    ("sd_d", "d"),
)
FORM_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("e_d", "e_d [m]", 4),
    ("e_beta", "e_β [°]", 3),
    ("e_theta", "e_θ [°]", 3),
)
FORM_METRICS: tuple[str, ...] = tuple(c[0] for c in FORM_COLUMNS)
#: Sigma-point filters of the goal check ("our sigma-point filters").
SIGMA_POINT: tuple[str, ...] = ("ukf", "cdkf", "srukf", "srcdkf", "ckf")
#: Thesis filters whose best cell the goal check compares with (Tables 4.1–4.3).
THESIS_KALMAN: tuple[str, ...] = ("ekf", "ukf", "cdkf")
#: Filters of the thesis's ranking (Tables 4.1–4.4).
RANKED: tuple[str, ...] = ("ekf", "ukf", "cdkf", "sppf")
#: Relative difference under which two average RMS count as a tie in the ranking.
RANK_TIE = 0.01
#: Filters of the σ table: the UKF (the Gaussian single-model filters nearly coincide)
#: and the IMM (the best at the tuned noise).
SIGMA_TABLE_FILTERS: tuple[str, ...] = ("ukf", "imm")
#: Filter whose σ the thesis-noise evidence compares the thesis's ``vc_wc`` values with.
EVIDENCE_FILTER = "ukf"
#: The thesis's metrics (Tables 4.1–4.4 rows), key and header.
GOAL_COLS: tuple[str, ...] = ("v", "w", "d", "beta", "theta")
_GOAL_HEAD: tuple[str, ...] = ("v", "ω", "d", "β", "θ")


def _all_profiles(cfg: ExperimentConfig) -> bool:
    """The thesis's average is over its five profiles: comparable only when we ran them."""
    return tuple(cfg.profiles) == TABLES4_PROFILES


def _thesis(tkey: str, row: str, cfg: ExperimentConfig) -> list[str]:
    """The thesis's (v, ω, d, β, θ) of ``row`` in column ``tkey`` as table cells."""
    vals = TABLES4.get(tkey, {}).get(row)
    if vals is None or (tkey == "avg" and not _all_profiles(cfg)):
        return ["–"] * 5
    return [f"{v:.2e}" if i == 1 else f"{v:.4g}" for i, v in enumerate(vals)]


def _sections(cfg: ExperimentConfig) -> list[tuple[str, str, str]]:
    """(summary key, thesis column, title): the average first, then each profile."""
    avg = ("avg", "avg", "average of profiles " + ", ".join(cfg.profiles))
    return [avg] + [(key, name, f"profile {name}") for key, name in cfg.sections()[:-1]]


def _goal_keys(cfg: ExperimentConfig) -> list[tuple[str, str]]:
    """(summary key, thesis column) of each profile the thesis has, then the average."""
    keys = [(k, name) for k, name in cfg.sections()[:-1] if name in TABLES4]
    return [*keys, ("avg", "avg")] if _all_profiles(cfg) else keys


def _ratio_row(label: str, ratio: np.ndarray) -> tuple[str, int]:
    """A goal-check row of ratios (bold where ≤ 1) and its count of cells won."""
    cells = [f"**{r:.2f}**" if r <= 1.0 else f"{r:.2f}" for r in ratio]
    won = int(np.sum(ratio <= 1.0))
    return report.row((label, *cells, f"{won}/{len(ratio)}")), won


def goal_check(est: Results, noise: str) -> list[str]:
    """Markdown lines: the goal cell by cell, and the IMM on ``vd_wd``.

    Every cell (profile or average × v, ω, d, β, θ): the best of our sigma-point
    filters (:data:`SIGMA_POINT`) divided by the best of the thesis's EKF, UKF and CDKF
    (Tables 4.1–4.3) in that cell; ≤ 1 (bold) matches or beats it. The won cells are
    counted per row and in all. The IMM on ``vd_wd`` is compared with both.

    Args:
        est: The estimation table of one noise preset.
        noise: Its name.
    """
    cfg, s = est.config, est.summary
    sp = [f for f in SIGMA_POINT if f in s]
    keys = _goal_keys(cfg)
    if not sp or not keys:
        return []
    out = [
        f"#### Goal check, `{noise}`: best of our sigma-point filters ({', '.join(sp)}) / "
        "best of the thesis's EKF, UKF, CDKF, cell by cell (≤ 1, bold: matches or beats)",
        "",
        *report.table_head(("profile", *_GOAL_HEAD, "cells won")),
    ]

    def best(key: str, rows: list[str]) -> np.ndarray:
        return np.array([min(s[f][key][c][0] for f in rows) for c in GOAL_COLS])

    def thesis(tkey: str) -> np.ndarray:
        return np.min([TABLES4[tkey][f] for f in THESIS_KALMAN], axis=0)

    won = total = 0
    for key, tkey in keys:
        line, n_won = _ratio_row(tkey, best(key, sp) / thesis(tkey))
        out.append(line)
        won, total = won + n_won, total + len(GOAL_COLS)
    out.append(report.row(("**all cells**", *[""] * len(GOAL_COLS), f"**{won}/{total}**")))
    if "imm" in s and "vd_wd" in cfg.profiles:
        key = str(cfg.profiles.index("vd_wd"))
        imm = best(key, ["imm"])
        for label, ref in (("best sigma-point", best(key, sp)), ("best thesis", thesis("vd_wd"))):
            out.append(_ratio_row(f"vd_wd: IMM / {label}", imm / ref)[0])
    out.append("")
    return out


def _order(values: dict[str, float]) -> str:
    """``"UKF < CDKF ≈ EKF < SPPF"``: ascending, ≈ between neighbours within :data:`RANK_TIE`."""
    names = sorted(values, key=values.__getitem__)
    text = names[0].upper()
    for prev, name in itertools.pairwise(names):
        tie = values[name] <= values[prev] * (1.0 + RANK_TIE)
        text += (" ≈ " if tie else " < ") + name.upper()
    return text


def _compatible(a: dict[str, float], b: dict[str, float]) -> bool:
    """No pair strictly ordered one way in ``a`` and the other way in ``b`` (ties agree)."""

    def less(v: dict[str, float], x: str, y: str) -> bool:
        return v[y] > v[x] * (1.0 + RANK_TIE)

    return not any(less(a, x, y) and less(b, y, x) for x in a for y in a if x != y)


def ranking(est: Results, noise: str) -> list[str]:
    """Markdown lines: the thesis's order of EKF, UKF, CDKF, SPPF by average RMS vs ours.

    One row per metric; neighbours within :data:`RANK_TIE` are ties (≈). "compatible":
    no pair of filters ordered one way by the thesis and the other way by us.
    """
    ranked = [f for f in RANKED if f in est.summary]
    if len(ranked) < 2 or not _all_profiles(est.config):
        return []
    out = [
        f"#### Ranking, `{noise}`: {', '.join(f.upper() for f in ranked)} by average RMS over "
        f"the five profiles (≈: within {RANK_TIE:.0%})",
        "",
        *report.table_head(("metric", "thesis (Tables 4.1–4.4)", "ours", "compatible")),
    ]
    for j, (col, head) in enumerate(zip(GOAL_COLS, _GOAL_HEAD)):
        theirs = {f: TABLES4["avg"][f][j] for f in ranked}
        ours = {f: est.summary[f]["avg"][col][0] for f in ranked}
        ok = "yes" if _compatible(theirs, ours) else "no"
        out.append(report.row((head, _order(theirs), _order(ours), ok)))
    out.append("")
    return out


def sigma_table(est: Results, noise: str) -> list[str]:
    """Markdown lines: a filter's own σ beside its RMS error, per profile, and the thesis's UKF.

    σ is the RMS over the profile phase of √P_ii (position: √(P_xx + P_yy); d: of the
    range seen from the true follower); a consistent filter has RMS ≈ σ. Where the
    filter is consistent, σ is what it can reach under this noise, to set beside the
    thesis's numbers, and d's σ is the e_d floor of a follower fed by it.
    """
    cfg = est.config
    out: list[str] = []
    for name in (f for f in SIGMA_TABLE_FILTERS if f in est.summary):
        head = ["profile", "NEES"]
        for label in ("v", "ω", "θ", "pos", "d"):
            head += [f"{label} RMS", f"{label} σ"]
        head += ["thesis UKF v", "thesis UKF ω", "thesis UKF θ"]
        out += [
            f"#### Predicted σ vs RMS error, `{noise}`, {name} (consistent: RMS ≈ σ, NEES ≈ 5; "
            "v [m/s], ω [rad/s], θ [rad], pos [m]; d σ: of the range from the true follower, "
            "the e_d of a follower holding the estimated slot exactly)",
            "",
            *report.table_head(head),
        ]
        for key, tkey, _ in _sections(cfg)[1:] + _sections(cfg)[:1]:
            s = est.summary[name][key]
            cells = [tkey, f"{s['nees'][0]:.1f}"]
            for sd, err in SIGMA_METRICS:
                fmt = ".2e" if err == "w" else ".4f"
                cells += [f"{s[err][0]:{fmt}}", f"{s[sd][0]:{fmt}}"]
            th = _thesis(tkey, "ukf", cfg)
            cells += [th[0], th[1], th[4]]
            out.append(report.row(cells))
        out.append("")
    return out


def thesis_evidence(est: Results, noise: str) -> list[str]:
    """Markdown lines: the thesis's ``vc_wc`` values over the σ its own noise allows.

    At the thesis's process noise our filters are consistent on ``vc_wc`` (NEES ≈ 5),
    so their σ there (:data:`EVIDENCE_FILTER`) is the RMS error a filter of that noise
    and the thesis's measurement σ (0.1 m, 5°, 5°) has on that leader. A thesis value
    below it (ratio < 1) cannot be such a filter's error: the thesis's sensor must have
    been finer than it states (``--sensor-scale 0.25`` comes near its EKF row).
    """
    cfg, s = est.config, est.summary
    if noise != "thesis" or EVIDENCE_FILTER not in s or "vc_wc" not in cfg.profiles:
        return []
    mine = s[EVIDENCE_FILTER][str(cfg.profiles.index("vc_wc"))]
    cols = (
        ("v", "sd_v", "v [m/s]", 0),
        ("w", "sd_w", "ω [rad/s]", 1),
        ("theta", "sd_theta", "θ [rad]", 4),
    )
    out = [
        f"#### The thesis's `vc_wc` against the σ its noise allows ({EVIDENCE_FILTER} at "
        f"`thesis`, NEES {mine['nees'][0]:.1f}): thesis / σ < 1 is below what a consistent "
        "filter with the stated noise reaches",
        "",
        *report.table_head(
            ("metric", "our RMS", "our σ", *(f"thesis {f.upper()}" for f in THESIS_KALMAN),
             *(f"{f.upper()} / σ" for f in THESIS_KALMAN))
        ),
    ]  # fmt: skip
    for err, sd, head, j in cols:
        fmt = ".2e" if err == "w" else ".4f"
        theirs = [TABLES4["vc_wc"][f][j] for f in THESIS_KALMAN]
        ratio = [f"{t / mine[sd][0]:.2f}" for t in theirs]
        cells = [
            head,
            f"{mine[err][0]:{fmt}}",
            f"{mine[sd][0]:{fmt}}",
            *(f"{t:.3g}" for t in theirs),
        ]
        out.append(report.row([*cells, *ratio]))
    out.append("")
    return out


def _estimation(est: Results, noise: str) -> list[str]:
    """Markdown lines: the estimation RMS sections of one noise preset."""
    cfg, S = est.config, est.config.seeds
    head = [
        "filter",
        *(h for _, h, _ in EST_COLUMNS),
        *(f"thesis {h}" for h in _GOAL_HEAD),
        "NEES",
        "NEES in 95 %",
        "µs/filter-step",
    ]
    role = {
        "tuned": " (judged: the estimator wrappers' default)",
        "thesis": " (the thesis's Sec. 4.3 noise, beside its tables)",
    }.get(noise, "")
    lines = [f"### Estimation RMS, process noise `{noise}`{role}", ""]
    for key, tkey, title in _sections(cfg):
        lines += [f"#### {title}", "", *report.table_head(head)]
        for row, by_key in est.summary.items():
            s = by_key[key]
            ours = [report.cell(s[k], d, S, sci=(k == "w")) for k, _, d in EST_COLUMNS]
            run = est.runs.get(row)
            extra = ["–"] * 3
            if run is not None:
                extra = [
                    report.cell(s["nees"], 2, S),
                    report.cell(s["nees_in"], 2, S),
                    f"{run.us_per_step:.1f}",
                ]
            lines.append(report.row([row, *ours, *_thesis(tkey, row, cfg), *extra]))
        lines.append("")
    return lines


def _formation(form: Results, noise: str, expert: str) -> list[str]:
    """Markdown lines: the closed-loop table of one noise preset."""
    cfg = form.config
    head = ["filter"]
    for _, tkey, _ in _sections(cfg):
        head += [f"{tkey} {h}" for _, h, _ in FORM_COLUMNS]
    lines = [f"### Formation RMS of the {expert} expert fed by each filter, `{noise}`", ""]
    lines += report.table_head(head)
    for row, by_key in form.summary.items():
        cells = [row]
        for key, _, _ in _sections(cfg):
            cells += [report.cell(by_key[key][k], d, cfg.seeds) for k, _, d in FORM_COLUMNS]
        lines.append(report.row(cells))
    lines.append("")
    return lines


def markdown(bench: FilterBench) -> str:
    """All tables as Markdown: per noise preset, estimation then formation, per profile."""
    cfg = bench.config
    lines: list[str] = []
    for noise in cfg.noises:
        est = bench.estimation[noise]
        lines += _estimation(est, noise)
        lines += goal_check(est, noise)
        lines += ranking(est, noise)
        lines += sigma_table(est, noise)
        lines += thesis_evidence(est, noise)
        if cfg.formation:
            lines += _formation(bench.formation[noise], noise, cfg.expert)
    return "\n".join(lines)


def write_csv(bench: FilterBench, out: Path) -> list[Path]:
    """Write the summaries (estimation, formation) and the per-follower rows."""
    cfg = bench.config
    keys = (*EST_METRICS, "nees", "nees_in", *(k for k, _ in SIGMA_METRICS))
    stats = ("mean", "std")
    est_rows, form_rows, raw_rows = [], [], []
    for noise in cfg.noises:
        est, form = bench.estimation[noise], bench.formation[noise]
        for row, by_key in est.summary.items():
            run = est.runs.get(row)
            cost = f"{run.us_per_step:.3g}" if run is not None else ""
            for key, tkey, _ in _sections(cfg):
                vals = report.summary_values(by_key[key], keys)
                thesis = TABLES4.get(tkey, {}).get(row, ("",) * 5)
                est_rows.append([noise, row, tkey, cfg.seeds, *vals, cost, *thesis])
        for row, by_key in form.summary.items():
            for key, tkey, _ in _sections(cfg):
                vals = report.summary_values(by_key[key], FORM_METRICS)
                form_rows.append([noise, row, tkey, cfg.seeds, *vals])
        merged = {r: {**m, **form.per_follower.get(r, {})} for r, m in est.per_follower.items()}
        for line in report.follower_rows(cfg, merged, (*keys, *FORM_METRICS)):
            raw_rows.append([noise, *line])
    head = ["noise", "filter", "profile", "seeds"]
    thesis_head = [f"thesis_{k}" for k in GOAL_COLS]
    return [
        report.write_csv(
            out / "estimators.csv",
            [*head, *(f"{k}_{s}" for k in keys for s in stats), "us_per_filter_step", *thesis_head],
            est_rows,
        ),
        report.write_csv(
            out / "estimators_formation.csv",
            [*head, *(f"{k}_{s}" for k in FORM_METRICS for s in stats)],
            form_rows,
        ),
        report.write_csv(
            out / "estimators_raw.csv",
            ["noise", "filter", "profile", "seed", "follower", *keys, *FORM_METRICS],
            raw_rows,
        ),
    ]
