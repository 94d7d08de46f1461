"""benchmarks/fuzz.py: run as a script from anywhere, it counts every drawn input once
and fails (exit 1, the first messages shown) when a property is violated."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import strategies

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "fuzz.py"


def test_fuzz_runs_as_a_script_outside_the_repo_and_prints_its_counts(tmp_path):
    cmd = [sys.executable, str(SCRIPT), "--configs", "4", "--walls", "2", "--actions", "3",
           "--resets", "3", "--filters", "3"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    rows = {line.split(" | ")[0].strip("| "): line for line in res.stdout.splitlines()}
    for name, n in [("configs", 4), ("walls", 2), ("actions", 3), ("resets", 3), ("filters", 3)]:
        cells = [c.strip() for c in rows[name].strip("|").split("|")]
        drawn, error, ran, failed = map(int, cells[1:5])
        assert (drawn, error + ran, failed) == (n, n, 0), rows[name]


def test_fuzz_counts_a_violated_property_and_exits_1(monkeypatch, capsys):
    spec = importlib.util.spec_from_file_location("fuzz_script", SCRIPT)
    fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fuzz)
    strategy, run = strategies.PROPERTIES["resets"]

    def broken(case):
        if case.valid:
            raise AssertionError("planted: observation outside its space")
        return run(case)

    monkeypatch.setitem(fuzz.PROPERTIES, "resets", (strategy, broken))
    zeros = ["--configs", "0", "--walls", "0", "--actions", "0", "--filters", "0"]
    assert fuzz.main([*zeros, "--resets", "20"]) == 1
    out = capsys.readouterr().out
    cells = [c.strip() for c in out.split("| resets |")[1].splitlines()[0].split("|")]
    assert int(cells[0]) == 20 and int(cells[3]) > 0  # drawn, failed otherwise
    assert "first failures (resets):" in out
    assert "AssertionError: planted: observation outside its space" in out
