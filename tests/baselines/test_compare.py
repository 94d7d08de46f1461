"""The shipped model loads and evaluates; the comparison table has every expert + learned rows."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from baselines.compare import best_expert, compare, markdown, run_policy, write_csv  # noqa: E402
from baselines.controllers import CONTROLLERS, ExperimentConfig, metrics, summarize  # noqa: E402
from formation_env.integrations.sb3 import SB3Policy, load_metadata  # noqa: E402

MODELS = Path(__file__).resolve().parents[2] / "examples" / "models"
SHIPPED = MODELS / "ppo_follower.zip"
SHIPPED_ALL = (SHIPPED, MODELS / "ppo_follower_random.zip", MODELS / "bc_follower.zip")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("path", SHIPPED_ALL, ids=lambda p: p.stem)
def test_shipped_model_is_small_and_documented(path):
    assert path.exists(), f"{path} is missing"
    assert path.stat().st_size < 5 * 2**20
    meta = load_metadata(path)
    assert meta["features"] == "tracking" and meta["algo"] == "PPO"
    assert meta["command"].startswith("python examples/")
    readme = (MODELS / "README.md").read_text()
    assert meta["command"] in readme, "the README must show the exact training command"


@pytest.mark.parametrize("path", SHIPPED_ALL[:2], ids=lambda p: p.stem)
def test_shipped_model_holds_the_formation_on_vc_wc(path):
    """Closed loop, 1 seed, short run: the learned follower stays within 2 cm RMS of e_d."""
    cfg = ExperimentConfig(controllers=("blended_hybrid",), profiles=("vc_wc",), seeds=1,
                           warmup_steps=150, steps=150)
    from baselines.compare import make_policy_env

    env = make_policy_env(cfg)
    policy = SB3Policy.load(path, env)
    act = policy.act_batch(env.reset(seed=0)[0])
    assert act.shape == (1, 5, 2) and act.dtype == np.float32 and np.all(np.abs(act) <= 1)
    run = run_policy("ppo", policy, cfg, env)
    e_d = summarize(metrics(run, cfg))["avg"]["e_d"][0]
    assert e_d < 0.02, f"RMS e_d {e_d:.4f} m"


def test_comparison_table_has_every_expert_and_learned_rows(tmp_path):
    cfg = ExperimentConfig(profiles=("vc_wc", "vc_wd"), seeds=2, warmup_steps=30, steps=40)
    res = compare([SHIPPED], cfg, progress=False)
    assert res.learned == ("ppo_follower",)
    assert set(CONTROLLERS) <= set(res.summary)
    table = markdown(res)
    for name in (*CONTROLLERS, "**ppo_follower** (learned)"):
        assert f"| {name} |" in table, name
    assert table.count("ratio ppo_follower /") == 3  # two profiles + the average
    assert " ± " in table  # mean ± std over 2 seeds
    assert best_expert(res, "avg") in CONTROLLERS
    rows = write_csv(res, tmp_path / "c.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * (len(CONTROLLERS) + 2)  # + static_fl @ offset + learned


def test_missing_metadata_is_a_clear_error(tmp_path):
    fake = tmp_path / "m.zip"
    fake.write_bytes(b"")
    with pytest.raises(FileNotFoundError, match="no metadata"):
        load_metadata(fake)
    (tmp_path / "m.json").write_text(json.dumps({"features": "raw", "algo": "DQN"}))
    with pytest.raises(ValueError, match="algo must be PPO"):
        SB3Policy.load(fake, None)


@pytest.mark.slow
def test_evaluate_cli_end_to_end(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, str(root / "examples" / "evaluate.py"), "--model", str(SHIPPED),
         "--seeds", "1", "--steps", "30", "--warmup", "20", "--out", str(tmp_path),
         "--no-progress", "--gif"],
        capture_output=True, text=True, cwd=root, timeout=600, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ppo_follower" in out.stdout and "ratio ppo_follower" in out.stdout
    assert (tmp_path / "compare.md").exists() and (tmp_path / "side_by_side.gif").exists()
