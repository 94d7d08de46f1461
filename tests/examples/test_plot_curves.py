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


def test_a_group_without_a_curve_and_an_empty_curve_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        plot_curves.main(["--group", "keep", "--out", str(tmp_path / "x.png")])
    assert "--group needs a label and at least one CSV" in capsys.readouterr().err
    empty = tmp_path / "e.csv"
    empty.write_text(HEADER)
    with pytest.raises(ValueError, match="has no rows"):
        plot_curves.read_curve(empty)
