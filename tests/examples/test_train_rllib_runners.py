"""examples/train_rllib.py trains the obstacles task with several env runners (local Ray)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib")

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_one_iteration_on_obstacles_with_two_env_runners(tmp_path):
    out = tmp_path / "rllib"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    run = subprocess.run(
        [sys.executable, "examples/train_rllib.py", "--task", "obstacles", "--env-runners", "2",
         "--iterations", "1", "--batch-size", "200", "--epochs", "1", "--max-cycles", "60",
         "--output", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    (row,) = json.loads((out / "history.json").read_text())
    assert row["env_runners"] == 2  # both remote runners sampled and stayed healthy
    assert row["env_steps"] >= 200


def test_an_unknown_task_is_refused_with_the_known_ones():
    run = subprocess.run(
        [sys.executable, "examples/train_rllib.py", "--task", "nope", "--iterations", "1"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
        timeout=120,
    )
    assert run.returncode == 2
    assert "unknown task 'nope'; known tasks: keep-v1" in run.stderr
    assert "office_random-v1" in run.stderr
