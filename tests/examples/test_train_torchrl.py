"""examples/train_torchrl.py: one tiny MAPPO and IPPO iteration each writes a curve, a run
record and a checkpoint that the benchmark loads and runs as ``torchrl:PATH``."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
import train_torchrl  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_one_iteration_writes_a_checkpoint_the_benchmark_runs(algo, tmp_path, capsys):
    from baselines.benchmark import evaluate, shorten
    from baselines.policies import make_policy
    from formation_env.integrations.torchrl import load_checkpoint
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    out = tmp_path / algo
    argv = ["--algo", algo, "--task", "keep", "--num-worlds", "2", "--n-steps", "8",
            "--total-frames", "16", "--minibatch", "8", "--epochs", "1",
            "--curve-episodes", "1", "--eval-episodes", "2", "--eval-cycles", "20",
            "--out", str(out), "--no-progress"]
    assert train_torchrl.main(argv) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["algo"] == algo and run["task"] == "keep-v1" and run["env_steps"] == 16
    assert run["n_agents"] == 5 and run["n_inputs"] == 12  # slot_ego, leader_ego, velocity, slot
    assert run["final"]["policy"] == f"torchrl:{out / 'policy.pt'}"
    assert run["final"]["episodes"] == 2 and run["command"].endswith("--no-progress")
    with (out / "curve.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["env_steps"]) for r in rows] == [16]
    assert 0.0 <= float(rows[0]["success_rate"]) <= 1.0 and float(rows[0]["rms_e_d"]) > 0

    actor, meta = load_checkpoint(out / "policy.pt")
    assert meta["obs_norm"]["var"][:2] == pytest.approx([0.04, 0.04])  # slot_ego / 0.2 m
    env = FormationVectorEnv(3, **get_task("keep").env_config())
    env, policy = make_policy(f"torchrl:{out / 'policy.pt'}", env)
    obs, _ = env.reset(seed=1_000_000)
    act = policy.act(obs, None)
    assert act.shape == (3, 5, 2) and np.all(np.abs(act) <= 1.0)
    np.testing.assert_array_equal(policy.act(obs, None), act)  # the mean action
    # by hand: the four fields, divided by their scales, through the saved actor's mean
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from formation_env.integrations.sb3 import FieldSelection

    x = FieldSelection.for_env(meta["fields"], env)(obs) / np.sqrt(meta["obs_norm"]["var"])
    td = TensorDict({("followers", "observation"): torch.as_tensor(x, dtype=torch.float32)},
                    batch_size=[3])
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mean = actor(td)["followers", "action"].numpy()
    np.testing.assert_allclose(act, mean, atol=1e-6)
    short, over = shorten(get_task("keep"), 20)
    row = evaluate(short, f"torchrl:{out / 'policy.pt'}", 2, overrides=over)
    assert row["rms_e_d"] == pytest.approx(run["final"]["rms_e_d"])


def test_an_unknown_task_or_a_procedural_one_is_refused(capsys):
    with pytest.raises(SystemExit):
        train_torchrl.main(["--algo", "ippo", "--task", "nope", "--out", "x"])
    assert "unknown task 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_torchrl.main(["--algo", "ippo", "--task", "office_random", "--out", "x"])
    assert "draws a map per episode" in capsys.readouterr().err


def test_a_torchrl_checkpoint_of_another_task_is_refused(tmp_path):
    from baselines.policies import make_policy
    from formation_env.integrations.torchrl import make_actor, save_checkpoint
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    path = save_checkpoint(tmp_path / "p.pt", make_actor(3, 9), {
        "n_agents": 3, "n_inputs": 9, "net": [64, 64], "share_params": True,
        "fields": ["slot_ego", "leader_ego", "velocity"], "obs_norm": None})
    env = FormationVectorEnv(1, **get_task("keep").env_config())
    with pytest.raises(ValueError, match=r"takes 3 followers × 9 inputs; this env gives 5 × 9"):
        make_policy(f"torchrl:{path}", env)
    with pytest.raises(ValueError, match=r"policy 'torchrl:nope.pt': no file nope.pt"):
        make_policy("torchrl:nope.pt", env)
