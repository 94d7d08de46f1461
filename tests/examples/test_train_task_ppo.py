"""examples/train_task_ppo.py: PPO on a task's raw observation writes a model whose .json
carries its normalisation, a learning curve on training seeds, and refuses bad tasks."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
import train_task_ppo


def test_a_short_run_writes_model_metadata_and_curve(tmp_path, capsys):
    from baselines.policies import make_policy
    from formation_env.integrations.features import ObsTransform
    from formation_env.integrations.sb3 import NormalizedTransform, SB3Policy
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    out = tmp_path / "m.zip"
    argv = ["--task", "keep", "--total-timesteps", "1000", "--num-worlds", "2",
            "--max-cycles", "40", "--n-steps", "50", "--batch-size", "100", "--n-epochs", "1",
            "--curve-every", "100", "--curve-episodes", "1", "--output", str(out),
            "--no-progress"]
    assert train_task_ppo.main(argv) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["task"] == "keep-v1" and meta["features"] == "raw" and meta["estimator"] is None
    assert meta["fields"] is None
    env = FormationVectorEnv(2, **{**get_task("keep").env_config(), "max_cycles": 40})
    F = ObsTransform.for_env("raw", env).space.shape[0]
    assert len(meta["obs_norm"]["mean"]) == len(meta["obs_norm"]["var"]) == F
    assert meta["timesteps"] >= 1000 and meta["command"].endswith("--no-progress")
    with open(str(out) + ".curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 2 and float(rows[-1]["env_steps"]) >= 1000 // 5
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 for r in rows)
    assert isinstance(SB3Policy.load(out, env).transform, NormalizedTransform)
    obs, _ = env.reset(seed=1_000_000)
    assert make_policy(f"sb3:{out}", env)[1].act(obs, None).shape == (2, 5, 2)


def test_a_field_selection_is_trained_saved_and_applied_on_evaluation(tmp_path, capsys):
    from baselines.policies import make_policy
    from formation_env.integrations.sb3 import FieldSelection, SB3Policy
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    out = tmp_path / "f.zip"
    fields = ["slot_ego", "leader_ego", "velocity", "slot"]
    argv = ["--task", "keep", "--total-timesteps", "500", "--num-worlds", "2",
            "--max-cycles", "30", "--warmup-steps", "10", "--n-steps", "50",
            "--batch-size", "100", "--n-epochs", "1", "--net", "32", "--gamma", "0.95",
            "--curve-every", "0", "--curve-episodes", "1", "--fields", *fields,
            "--no-norm-obs", "--output", str(out), "--no-progress"]
    assert train_task_ppo.main(argv) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["fields"] == fields and meta["obs_norm"] is None
    assert meta["env"]["warmup_steps"] == 10 and meta["ppo"]["net"] == [32]
    assert meta["ppo"]["gamma"] == 0.95
    env = FormationVectorEnv(2, **get_task("keep").env_config())
    pol = SB3Policy.load(out, env)
    assert isinstance(pol.transform, FieldSelection) and pol.transform.fields == fields
    assert pol.model.observation_space.shape == (12,)
    obs, _ = env.reset(seed=1_000_000)
    assert make_policy(f"sb3:{out}", env)[1].act(obs, None).shape == (2, 5, 2)


def test_an_unknown_field_is_refused_with_the_known_ones(tmp_path, capsys):
    with pytest.raises(SystemExit):
        train_task_ppo.main(["--task", "keep", "--total-timesteps", "10", "--num-worlds", "1",
                             "--fields", "slot_ego", "lidar", "--output", str(tmp_path / "m")])
    err = capsys.readouterr().err
    assert "unknown observation field 'lidar'" in err and "leader_ego (5)" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--task", "nope"], "unknown task 'nope'"),
        (["--task", "office_random"], "draws a map per episode"),
        (["--task", "keep", "--estimator", "ekf"], "does not allow estimator wrappers"),
        (["--task", "keep_measured", "--estimator", "kf"], "--estimator must be one of ["),
    ],
)
def test_bad_tasks_are_refused(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        train_task_ppo.main([*argv, "--total-timesteps", "10", "--output", str(tmp_path / "m")])
    assert message in capsys.readouterr().err


def test_obs_scale_makes_a_fixed_normalisation_per_field_element():
    norm = train_task_ppo.scale_norm(["slot_ego=0.2", "leader_ego=1,1,1,0.3,0.1"],
                                     ["slot_ego", "leader_ego", "velocity"], [2, 5, 2])
    assert norm["mean"] == [0.0] * 9 and norm["clip"] == 10.0 and norm["epsilon"] == 0.0
    assert norm["var"] == pytest.approx([0.04, 0.04, 1, 1, 1, 0.09, 0.01, 1, 1])
    for bad, message in [(["pose=1"], "'pose' is not one of --fields"),
                         (["slot_ego=1,2,3"], "give one scale > 0, or 2"),
                         (["slot_ego=-1"], "give one scale > 0"),
                         (["slot_ego=x"], "give one scale > 0")]:
        with pytest.raises(ValueError, match=message):
            train_task_ppo.scale_norm(bad, ["slot_ego", "leader_ego"], [2, 5])


def _clone(tmp_path, fields):
    """A tiny examples/bc.py --task clone on ``fields`` (slot_ego scaled by 0.05)."""
    import bc

    out = tmp_path / "bc.zip"
    assert bc.main(["--task", "keep", "--fields", *fields, "--obs-scale", "slot_ego=0.05",
                    "--episodes", "1", "--rounds", "0", "--epochs", "2", "--max-cycles", "20",
                    "--net", "16", "--no-eval", "--output", str(out)]) == 0
    return out


def test_init_starts_from_the_given_weights(tmp_path, capsys):
    import torch
    from stable_baselines3 import PPO

    fields = ["slot_ego", "leader_ego", "velocity", "slot"]
    init, out = _clone(tmp_path, fields), tmp_path / "ft.zip"
    argv = ["--task", "keep", "--total-timesteps", "100", "--num-worlds", "1",
            "--max-cycles", "20", "--n-steps", "20", "--batch-size", "100", "--n-epochs", "1",
            "--net", "16", "--lr", "0", "--curve-every", "0", "--curve-episodes", "1",
            "--fields", *fields, "--no-norm-obs", "--obs-scale", "slot_ego=0.05",
            "--init", str(init), "--no-norm-reward", "--output", str(out), "--no-progress"]
    assert train_task_ppo.main(argv) == 0  # lr 0: the weights stay the initial ones
    before = PPO.load(init, device="cpu").policy.state_dict()
    after = PPO.load(out, device="cpu").policy.state_dict()
    assert before.keys() == after.keys()
    assert all(torch.equal(before[k], after[k]) for k in before)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["init"] == str(init) and meta["fields"] == fields
    assert meta["norm_reward"] is False and meta["obs_norm"] == json.loads(
        init.with_suffix(".json").read_text())["obs_norm"]
    start = json.loads(init.with_suffix(".json").read_text())["env_steps"]
    assert meta["init_env_steps"] == start and meta["env_steps"] == start + 100 // 5
    with open(str(out) + ".curve.csv") as fh:
        steps = [int(r["env_steps"]) for r in csv.DictReader(fh)]
    assert steps == [start + 20]  # the final row, counted on from the clone's env-steps


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--fields", "slot_ego", "velocity", "--no-norm-obs", "--obs-scale", "slot_ego=0.05"],
         "its fields is ['slot_ego', 'leader_ego'"),
        (["--fields", "slot_ego", "leader_ego", "--no-norm-obs"], "its obs_norm is {"),
        (["--fields", "slot_ego", "leader_ego"], "--init needs --no-norm-obs"),
    ],
)
def test_init_refuses_a_model_of_other_inputs(extra, message, tmp_path, capsys):
    init = _clone(tmp_path, ["slot_ego", "leader_ego"])
    with pytest.raises(SystemExit):
        train_task_ppo.main(["--task", "keep", "--total-timesteps", "10", "--num-worlds", "1",
                             "--net", "16", "--init", str(init), *extra,
                             "--output", str(tmp_path / "m.zip")])
    assert message in capsys.readouterr().err


def test_rewards_are_scaled_unless_told_not_to():
    from formation_env.integrations.sb3 import sb3_vec_env
    from formation_env.tasks import get_task

    venv = sb3_vec_env(1, features="raw", **get_task("keep").env_config())
    zeros = np.zeros((venv.num_envs, 2), np.float32)
    rewards = []
    for flag in (True, False):
        norm = train_task_ppo._normalizer(venv, 0.98, False, norm_reward=flag)[0]
        assert norm.norm_reward is flag and norm.norm_obs is False
        norm.seed(3)
        norm.reset()
        rewards.append(norm.step(zeros)[1])
    venv.seed(3)
    venv.reset()
    raw = venv.step(zeros)[1]
    np.testing.assert_array_equal(rewards[1], raw)  # the env's own rewards reach PPO
    assert not np.allclose(rewards[0], raw)  # scaled by the running return std


def test_init_refuses_a_clone_seen_through_another_estimator(tmp_path, capsys):
    import bc

    init = tmp_path / "bc.zip"
    fields = ["slot_ego", "velocity"]  # fields of the bare env and of the wrapped one
    assert bc.main(["--task", "keep_measured", "--estimator", "ekf", "--fields", *fields,
                    "--episodes", "1", "--rounds", "0", "--epochs", "1", "--max-cycles", "10",
                    "--net", "16", "--no-eval", "--output", str(init)]) == 0
    with pytest.raises(SystemExit):
        train_task_ppo.main(["--task", "keep_measured", "--total-timesteps", "10",
                             "--num-worlds", "1", "--net", "16", "--fields", *fields,
                             "--no-norm-obs", "--init", str(init),
                             "--output", str(tmp_path / "m.zip")])
    assert "its estimator is 'ekf', this run's is None" in capsys.readouterr().err
