"""examples/train_sb3_ppo.py end to end: a tiny run writes the model, metadata, checkpoints."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_train_cli_writes_model_metadata_and_checkpoints(tmp_path):
    out = tmp_path / "m.zip"
    cmd = [
        sys.executable, str(ROOT / "examples" / "train_sb3_ppo.py"),
        "--total-timesteps", "2000", "--output", str(out), "--seed", "1",
        "--num-worlds", "2", "--n-steps", "100", "--batch-size", "500", "--max-cycles", "80",
        "--checkpoint-every", "1000", "--eval-every", "1000", "--no-progress",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    from formation_env.integrations.sb3 import load_metadata

    meta = load_metadata(out)
    assert meta["timesteps"] >= 2000 and meta["features"] == "tracking"
    assert "--total-timesteps 2000" in meta["command"]
    assert list((tmp_path / "m_ckpt").glob("m_*_steps.zip"))
    rows = Path(str(out) + ".progress.csv").read_text().splitlines()
    assert rows[0] == "timesteps,minutes,ep_rew_mean,rms_e_d" and len(rows) >= 3


def test_train_cli_rejects_tracking_without_leader_velocity(tmp_path):
    cmd = [
        sys.executable, str(ROOT / "examples" / "train_sb3_ppo.py"),
        "--total-timesteps", "10", "--output", str(tmp_path / "m.zip"),
        "--leader-info", "measured",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=120, check=False)
    assert res.returncode == 2
    assert "needs --estimator" in res.stderr
