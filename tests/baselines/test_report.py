"""The shared writer and command line of the runners: cells, CSV rows, options, --help."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from baselines import compare, controllers, estimators, report
from baselines.estimators import EstimationConfig
from baselines.experiment import ExperimentConfig


def test_cell_formats_mean_and_std() -> None:
    assert report.cell((0.12345, 0.01), 4, seeds=1) == "0.1235"
    assert report.cell((0.12345, 0.01), 4, seeds=3) == "0.1235 ± 0.0100"
    assert report.cell((1.234e-3, 5e-5), 5, seeds=2, sci=True) == "1.234e-03 ± 5.000e-05"
    assert report.cell((np.nan, np.nan), 4, seeds=3) == "–"
    assert report.table_head(["a", "b"]) == ["| a | b |", "|---|---|"]


def test_follower_rows_number_the_seeds_and_leave_missing_metrics_blank(tmp_path) -> None:
    cfg = ExperimentConfig(profiles=("vc_wc", "vd_wd"), seeds=2, base_seed=10)
    m = {"x": np.arange(8.0).reshape(2, 2, 2)}
    rows = list(report.follower_rows(cfg, {"r": m}, ["x", "y"]))
    assert rows[0] == ["r", "vc_wc", 10, 0, "0", ""]
    assert rows[-1] == ["r", "vd_wd", 13, 1, "7", ""]  # world p·S + k = 3
    path = report.write_csv(tmp_path / "f.csv", ["row", "profile", "seed", "f", "x", "y"], rows)
    with path.open() as fh:
        got = list(csv.DictReader(fh))
    assert len(got) == 8 and got[5] == {
        "row": "r",
        "profile": "vd_wd",
        "seed": "12",
        "f": "1",
        "x": "5",
        "y": "",
    }


def _parser(quick: bool = True):
    return report.experiment_parser(
        "prog", "what", ExperimentConfig(), out=Path("o"), quick="q" if quick else None
    )


def test_quick_sizes_yield_to_the_sizes_given() -> None:
    p = _parser()
    quick = {"seeds": 1, "steps": 200, "warmup_steps": 150}
    cfg = report.config_from_args(
        p, p.parse_args(["--quick", "--steps", "7"]), ExperimentConfig, quick
    )
    assert (cfg.seeds, cfg.steps, cfg.warmup_steps) == (1, 7, 150)
    cfg = report.config_from_args(p, p.parse_args(["--warmup", "3"]), ExperimentConfig, quick)
    assert (cfg.seeds, cfg.steps, cfg.warmup_steps) == (3, 600, 3)  # the config's defaults


def test_a_bad_value_exits_with_the_config_message(capsys) -> None:
    p = _parser()
    with pytest.raises(SystemExit) as exc:
        report.config_from_args(p, p.parse_args(["--seeds", "0"]), ExperimentConfig, {})
    assert exc.value.code == 2
    assert "ExperimentConfig.seeds must be an int >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("runner", "cfg"),
    [
        (controllers, ExperimentConfig()),
        (estimators, EstimationConfig()),
        (compare, ExperimentConfig()),
    ],
    ids=["controllers", "estimators", "compare"],
)
def test_help_states_the_defaults_the_runner_uses(runner, cfg, capsys) -> None:
    with pytest.raises(SystemExit):
        runner.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    assert f"seeds per profile (default: {cfg.seeds})" in text
    assert f"(default: {cfg.steps} = {cfg.steps * cfg.dt:g} s at dt {cfg.dt:g} s)" in text
    assert f"(default: {cfg.warmup_steps} = {cfg.warmup_steps * cfg.dt:g} s)" in text
    assert f"leader profiles after the warm-up (default: {' '.join(cfg.profiles)})" in text
    for flag in ("--out", "--quick", "--base-seed", "--no-plots", "--no-progress"):
        assert flag in text
