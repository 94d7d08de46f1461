"""Behaviour cloning example: labels come from infos["expert_action"], the actor fits them."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")


def _example(name):
    """The script examples/<name>.py as a module (the examples are not a package)."""
    if name not in sys.modules:
        path = Path(__file__).resolve().parents[2] / "examples" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        sys.modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[name])
    return sys.modules[name]


collect, fit_actor = _example("bc").collect, _example("bc").fit_actor
env_kwargs, make_model = _example("train_sb3_ppo").env_kwargs, _example("train_sb3_ppo").make_model


def test_collect_and_fit_reduce_the_imitation_error():
    torch.set_num_threads(1)
    kw = env_kwargs(max_cycles=40)
    model = make_model(kw, seed=0, num_worlds=1, n_steps=16, batch_size=80)
    transform = model.get_env().transform
    x, y = collect(kw, transform, episodes=2, seed=0)
    assert x.shape == (2 * 40 * 5, 15) and y.shape == (2 * 40 * 5, 2)
    assert np.all(np.abs(y) <= 1.0) and np.abs(y).max() > 0.05
    with torch.no_grad():
        before = float(
            (
                (
                    model.policy.action_net(
                        model.policy.mlp_extractor.forward_actor(torch.as_tensor(x))
                    )
                    - torch.as_tensor(y)
                )
                ** 2
            ).mean()
        )
    after = fit_actor(model, x, y, epochs=20, seed=0)
    assert after < 0.5 * before, (before, after)


def test_world_labels_are_the_memoryless_experts_whoever_drives():
    from controllers.expert import expert_policy
    from formation_env.integrations.features import ObsTransform
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    cfg = {**get_task("keep").env_config(), "max_cycles": 30}
    transform = ObsTransform.for_env("raw", FormationVectorEnv(1, **cfg))  # whole rows
    still = lambda x: np.zeros((len(x), 2), np.float32)  # noqa: E731 - the clone stands
    x, y = _example("bc").collect_worlds(cfg, transform, 2, 7, still, 0.0, "dynamic_fl")
    assert x.shape == (30 * 2 * 5, 44) and y.shape == (30 * 2 * 5, 2)
    fresh = expert_policy("dynamic_fl", FormationVectorEnv(2, **cfg))
    want = []
    for rows in x.reshape(30, 2, 5, 44):
        fresh.controller.reset()  # ξ from this row's applied speed, not from past labels
        want.append(fresh.act_batch(rows))
    np.testing.assert_allclose(y, np.concatenate(want).reshape(-1, 2), atol=1e-6)
    assert np.abs(y[-10:, 0]).max() > 0.05  # the robots stand still, the expert wants to go


def test_a_task_clone_records_its_fields_and_evaluates(tmp_path):
    from baselines.policies import make_policy
    from formation_env.integrations.sb3 import FieldSelection, NormalizedTransform, SB3Policy
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    out = tmp_path / "bc.zip"
    fields = ["slot_ego", "leader_ego", "velocity", "slot"]
    argv = ["--task", "keep", "--fields", *fields, "--obs-scale", "slot_ego=0.05",
            "--expert", "approx_linearization", "--episodes", "2", "--rounds", "1",
            "--epochs", "2", "--final-lr", "1e-4", "--max-cycles", "20", "--net", "16",
            "--curve-episodes", "1", "--no-eval", "--output", str(out)]
    assert _example("bc").main(argv) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["task"] == "keep-v1" and meta["features"] == "raw" and meta["fields"] == fields
    assert meta["expert"] == "approx_linearization" and meta["net"] == [16]
    assert meta["obs_norm"]["var"][:3] == pytest.approx([0.0025, 0.0025, 1.0])
    assert [r["samples"] for r in meta["bc"]] == [2 * 20 * 5, 2 * 2 * 20 * 5]
    assert meta["env_steps"] == 2 * 2 * 20 + 2 * 20 * 32  # labelled + the critic's rollouts
    with open(str(out) + ".curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["env_steps"]) for r in rows] == [2 * 20, 2 * 2 * 20]  # after each round
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 and float(r["rms_e_d"]) > 0 for r in rows)
    env = FormationVectorEnv(2, **get_task("keep").env_config())
    pol = SB3Policy.load(out, env)
    assert isinstance(pol.transform, NormalizedTransform)
    assert isinstance(pol.transform.base, FieldSelection) and pol.transform.base.fields == fields
    obs, _ = env.reset(seed=1_000_000)
    act = make_policy(f"sb3:{out}", env)[1].act(obs, None)
    assert act.shape == (2, 5, 2) and np.all(np.isfinite(act))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--fields", "slot_ego"], "--fields and --obs-scale need --task"),
        (["--task", "keep", "--leader", "vc_wd"], "--leader is the task's"),
        (["--task", "keep", "--fields", "lidar"], "unknown observation field 'lidar'"),
        (["--task", "office_random"], "draws a map per episode"),
    ],
)
def test_bad_clone_options_are_refused(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        _example("bc").main([*argv, "--output", str(tmp_path / "m.zip")])
    assert message in capsys.readouterr().err


def test_estimated_world_labels_are_the_expert_fed_by_the_same_estimate():
    from controllers.expert import expert_policy
    from estimators.wrappers import VectorLeaderStateEstimator
    from formation_env.integrations.features import ObsTransform
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    cfg = {**get_task("keep_measured").env_config(), "max_cycles": 30}
    wrapped = VectorLeaderStateEstimator(FormationVectorEnv(1, **cfg), filter="ekf")
    D = wrapped.single_observation_space.shape[0]  # the raw row + the estimator's fields
    transform = ObsTransform.for_env("raw", wrapped)  # whole wrapped rows
    still = lambda x: np.zeros((len(x), 2), np.float32)  # noqa: E731 - the clone stands
    x, y = _example("bc").collect_worlds(
        cfg, transform, 2, 7, still, 0.0, "dynamic_fl", estimator="ekf"
    )
    assert x.shape == (30 * 2 * 5, D) and y.shape == (30 * 2 * 5, 2)
    L = wrapped.obs_layout
    assert np.all(x[:, L["leader_estimate_var"]] > 0)  # the filter's rows, not zeros
    fresh = expert_policy("dynamic_fl", VectorLeaderStateEstimator(FormationVectorEnv(2, **cfg)))
    want = []
    for rows in x.reshape(30, 2, 5, D):
        fresh.controller.reset()  # ξ from this row's applied speed, not from past labels
        want.append(fresh.act_batch(rows))
    np.testing.assert_allclose(y, np.concatenate(want).reshape(-1, 2), atol=1e-6)
    bare = expert_policy("dynamic_fl", FormationVectorEnv(2, **cfg))  # its own α-β tracker
    raw = x.reshape(30, 2, 5, D)[..., : FormationVectorEnv(1, **cfg).single_observation_space.shape[0]]
    theirs = np.concatenate([bare.act_batch(rows) for rows in raw]).reshape(-1, 2)
    assert np.abs(theirs - y).max() > 0.05  # so the labels above are the estimate's


def test_a_clone_behind_an_estimator_records_it_and_is_scored_behind_it(tmp_path):
    from baselines.policies import make_policy
    from estimators.wrappers import VectorLeaderStateEstimator
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    out = tmp_path / "bc.zip"
    fields = ["slot_estimate_ego", "leader_estimate_ego", "velocity", "slot"]
    argv = ["--task", "keep_measured", "--estimator", "ekf", "--fields", *fields,
            "--obs-scale", "slot_estimate_ego=0.1", "--expert", "dynamic_fl",
            "--episodes", "2", "--rounds", "1", "--epochs", "2", "--max-cycles", "20",
            "--net", "16", "--curve-episodes", "1", "--eval-episodes", "1",
            "--output", str(out)]
    assert _example("bc").main(argv) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["task"] == "keep_measured-v1" and meta["estimator"] == "ekf"
    assert meta["fields"] == fields and meta["obs_norm"]["var"][:2] == pytest.approx([0.01] * 2)
    assert 0.0 <= meta["eval_train"]["success_rate"] <= 1.0 and meta["eval_train"]["rms_e_d"] > 0
    with open(str(out) + ".curve.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 2  # one row per round, scored behind the filter
    env = FormationVectorEnv(2, **get_task("keep_measured").env_config())
    seen, pol = make_policy(f"sb3:{out}", env)
    assert isinstance(seen, VectorLeaderStateEstimator)  # the benchmark wraps it the same way
    obs, _ = seen.reset(seed=1_000_000)
    act = pol.act(obs, None)
    assert act.shape == (2, 5, 2) and np.all(np.isfinite(act))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--estimator", "ekf"], "--estimator needs --task"),
        (["--task", "keep", "--estimator", "ekf"],
         "task 'keep' does not allow estimator wrappers"),
        (["--task", "keep_measured", "--estimator", "kf"], "--estimator must be one of ["),
    ],
)
def test_bad_estimator_options_are_refused(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        _example("bc").main([*argv, "--output", str(tmp_path / "m.zip")])
    assert message in capsys.readouterr().err


def test_a_torchrl_clone_fits_its_labels_and_its_exploration_scale():
    pytest.importorskip("torchrl")
    from formation_env.integrations.torchrl import GROUP, make_actor

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 6)).astype(np.float32)  # 100 world-steps of 3 followers
    y = np.tanh(x[:, :2] - 0.5 * x[:, 2:4]).astype(np.float32)
    actor = make_actor(3, 6, [32], init_scale=0.4)
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    def predict():
        td = TensorDict({(GROUP, "observation"): torch.as_tensor(x).reshape(100, 3, 6)}, [100])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = actor(td)
        return td[GROUP, "action"].reshape(-1, 2).numpy(), td[GROUP, "scale"].numpy()

    before = float(np.mean((predict()[0] - y) ** 2))
    mse = _example("bc").fit_torchrl_actor(actor, x, y, epochs=500, seed=0, scale=0.1)
    act, scale = predict()
    assert float(np.mean((act - y) ** 2)) == pytest.approx(mse, rel=0.5)
    assert mse < 0.2 * before, (before, mse)
    assert np.abs(scale - 0.1).mean() < 0.03  # the fine-tune's exploration (0.4 untrained)
    with pytest.raises(ValueError, match=r"multiple of 3 rows \(whole world-steps\), got 299"):
        _example("bc").fit_torchrl_actor(actor, x[:299], y[:299], epochs=1, seed=0)


def test_a_torchrl_clone_of_des_runs_as_a_torchrl_policy(tmp_path):
    pytest.importorskip("torchrl")
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from baselines.policies import make_policy
    from formation_env.integrations.sb3 import FieldSelection
    from formation_env.integrations.torchrl import load_checkpoint
    from formation_env.tasks import get_task
    from formation_env.vector import FormationVectorEnv

    out = tmp_path / "bc.pt"
    argv = ["--format", "torchrl", "--task", "obstacles", "--expert", "des", "--episodes", "2",
            "--rounds", "1", "--epochs", "1", "--max-cycles", "15", "--no-eval",
            "--output", str(out)]
    assert _example("bc").main(argv) == 0
    actor, meta = load_checkpoint(out)
    defaults = _example("train_torchrl").DEFAULTS["obstacles"]
    assert meta["fields"] == defaults["fields"] and meta["n_agents"] == 3
    assert meta["n_inputs"] == 16 + 2 + 5 + 2 + 3 and meta["net"] == [64, 64]
    assert meta["obs_norm"]["var"][:16] == pytest.approx([49.0] * 16)  # sonar / 7 m
    # the stateful expert labels every world for the whole (shortened) episode, each round
    assert [r["samples"] for r in meta["bc"]] == [15 * 2 * 3, 2 * 15 * 2 * 3]
    assert meta["env_steps"] == 2 * 15 * 2 and meta["expert"] == "des"
    env = FormationVectorEnv(2, **get_task("obstacles").env_config())
    env, policy = make_policy(f"torchrl:{out}", env)
    obs, _ = env.reset(seed=1_000_000)
    act = policy.act(obs, None)
    x = FieldSelection.for_env(meta["fields"], env)(obs) / np.sqrt(meta["obs_norm"]["var"])
    td = TensorDict({("followers", "observation"): torch.as_tensor(np.clip(x, -10, 10),
                                                                   dtype=torch.float32)}, [2])
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mean = actor(td)["followers", "action"].numpy()
    assert act.shape == (2, 3, 2)
    np.testing.assert_allclose(act, mean, atol=1e-6)


def test_a_torchrl_clone_needs_a_task_and_a_pt_output(tmp_path, capsys):
    with pytest.raises(SystemExit):
        _example("bc").main(["--format", "torchrl", "--output", str(tmp_path / "m.pt")])
    assert "--format torchrl needs --task" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _example("bc").main(["--format", "torchrl", "--task", "obstacles",
                             "--output", str(tmp_path / "m.zip")])
    assert "--output must end in .pt, got" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _example("bc").main(["--format", "torchrl", "--task", "keep_measured", "--estimator",
                             "ekf", "--output", str(tmp_path / "m.pt")])
    assert "--estimator is not supported with --format torchrl" in capsys.readouterr().err
