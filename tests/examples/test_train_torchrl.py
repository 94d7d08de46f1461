"""examples/train_torchrl.py: one tiny MAPPO and IPPO iteration each writes a curve, a run
record and a checkpoint that the benchmark loads and runs as ``torchrl:PATH``."""

from __future__ import annotations

import csv
import json
import re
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


def _clone_checkpoint(path, **changes):
    """A checkpoint as ``examples/bc.py --format torchrl`` writes one for the tiny keep
    runs below (their fields, scales and net), with random non-default weights."""
    from train_task_ppo import scale_norm

    from formation_env.integrations.torchrl import make_actor, save_checkpoint

    keep = train_torchrl.DEFAULTS["keep"]
    meta = {"algo": "bc", "n_agents": 5, "n_inputs": 12, "net": [8], "share_params": True,
            "fields": keep["fields"], "init_scale": 0.4,
            "obs_norm": scale_norm(keep["obs_scale"], keep["fields"], [2, 5, 2, 3]),
            "estimator": None, "env_steps": 1000}
    meta.update(changes)
    torch.manual_seed(3)
    actor = make_actor(5, 12, meta["net"], init_scale=meta["init_scale"])
    with torch.no_grad():
        for w in actor.parameters():
            w.add_(torch.randn_like(w))
    return save_checkpoint(path, actor, meta), actor


_TINY = ["--algo", "mappo", "--task", "keep", "--num-worlds", "2", "--n-steps", "8",
         "--total-frames", "16", "--minibatch", "8", "--epochs", "1", "--net", "8",
         "--curve-every", "0", "--eval-episodes", "1", "--eval-cycles", "5", "--no-progress"]


def test_init_warm_starts_the_actor_from_the_checkpoint(tmp_path):
    from formation_env.integrations.torchrl import load_checkpoint

    ckpt, clone = _clone_checkpoint(tmp_path / "bc.pt")
    # the only batch fits the critic alone: the saved actor is the checkpoint's, weight for weight
    out = tmp_path / "warm"
    argv = [*_TINY, "--init", str(ckpt), "--critic-warmup", "1", "--out", str(out)]
    assert train_torchrl.main(argv) == 0
    actor, meta = load_checkpoint(out / "policy.pt")
    want = clone.state_dict()
    assert set(actor.state_dict()) == set(want)
    for key, value in actor.state_dict().items():
        torch.testing.assert_close(value, want[key], rtol=0, atol=0, msg=key)
    assert meta["init"] == str(ckpt) and meta["init_env_steps"] == 1000
    assert meta["env_steps"] == 1000 + 16  # the curve counts on from the clone's steps
    # without the warm-up the PPO update moves it (the warm start is the starting point)
    out = tmp_path / "tuned"
    assert train_torchrl.main([*_TINY, "--init", str(ckpt), "--out", str(out)]) == 0
    tuned, _ = load_checkpoint(out / "policy.pt")
    moved = [k for k, v in tuned.state_dict().items() if not torch.equal(v, want[k])]
    assert moved, "one PPO update changed no actor weight"


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"net": [16]}, r"its net is \[16\], this run's is \[8\]"),
        ({"fields": ["slot_ego", "leader_ego", "velocity", "goal"]},
         r"its fields is \['slot_ego', 'leader_ego', 'velocity', 'goal'\]"),
        ({"obs_norm": None}, r"its obs_norm is None, this run's is \{'mean'"),
        ({"init_scale": 1.0}, r"its init_scale is 1.0, this run's is 0.4"),
    ],
)
def test_init_refuses_a_checkpoint_of_other_inputs_or_net(changes, message, tmp_path, capsys):
    ckpt, _ = _clone_checkpoint(tmp_path / "bc.pt", **changes)
    with pytest.raises(SystemExit):
        train_torchrl.main([*_TINY, "--init", str(ckpt), "--out", str(tmp_path / "o")])
    assert re.search(message, capsys.readouterr().err)


def test_init_refuses_a_file_that_is_no_checkpoint(tmp_path, capsys):
    with pytest.raises(SystemExit):
        train_torchrl.main([*_TINY, "--init", str(tmp_path / "none.pt"), "--out", str(tmp_path)])
    assert "no TorchRL checkpoint" in capsys.readouterr().err
