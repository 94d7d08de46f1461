"""examples/plot_curves.py: mean ± std of learning curves over seeds, put on one grid."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
import plot_curves

HEADER = "env_steps,timesteps,minutes,cpu_minutes,success_rate,rms_e_d\n"


def test_curves_of_two_seeds_make_one_figure(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(HEADER + "0,0,0,0,0.0,10\n100,500,1,1,0.5,1\n200,1000,2,2,1.0,0.1\n")
    b.write_text(HEADER + "0,0,0,0,0.0,8\n150,750,1,1,0.5,2\n")
    assert plot_curves.read_curve(b)["rms_e_d"].tolist() == [8.0, 2.0]
    out = tmp_path / "c.png"
    assert plot_curves.main(["--group", "keep", str(a), str(b), "--out", str(out)]) == 0
    assert out.stat().st_size > 5000


def test_summary_holds_mean_and_std_on_the_shortest_grid(tmp_path):
    import csv

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text(HEADER + "0,0,0,0,0.0,10\n100,500,1,1,0.5,1\n200,1000,2,2,1.0,0.1\n")
    b.write_text(HEADER + "0,0,0,0,0.0,8\n150,750,1,1,1.0,2\n")
    out, summary = tmp_path / "c.png", tmp_path / "s.csv"
    argv = ["--group", "keep", str(a), str(b), "--ref", "expert", "0.006",
            "--summary", str(summary), "--out", str(out)]
    assert plot_curves.main(argv) == 0
    rows = list(csv.DictReader(summary.open()))
    assert [int(r["env_steps"]) for r in rows] == [0, 150]
    # a at 150 steps: e_d 0.55 (interpolated), success 0.75; b: e_d 2, success 1
    assert float(rows[1]["rms_e_d_mean"]) == pytest.approx((0.55 + 2.0) / 2)
    assert float(rows[1]["rms_e_d_std"]) == pytest.approx(abs(2.0 - 0.55) / 2)
    assert float(rows[1]["success_mean"]) == pytest.approx(0.875)
    assert float(rows[0]["rms_e_d_mean"]) == pytest.approx(9.0)


def test_a_reference_without_a_number_is_refused(tmp_path, capsys):
    a = tmp_path / "a.csv"
    a.write_text(HEADER + "0,0,0,0,0.0,10\n")
    with pytest.raises(SystemExit):
        plot_curves.main(["--group", "k", str(a), "--ref", "expert", "x",
                          "--out", str(tmp_path / "c.png")])
    assert "--ref 'expert' needs an e_d in metres" in capsys.readouterr().err


def test_a_group_without_a_curve_and_an_empty_curve_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        plot_curves.main(["--group", "keep", "--out", str(tmp_path / "x.png")])
    assert "--group needs a label and at least one CSV" in capsys.readouterr().err
    empty = tmp_path / "e.csv"
    empty.write_text(HEADER)
    with pytest.raises(ValueError, match="has no rows"):
        plot_curves.read_curve(empty)
