"""The benchmark: success definitions on known-good and known-bad rollouts, metrics equal
to a rollout scored by hand, seeds, the results schema and the errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baselines import benchmark
from baselines.benchmark import ROW_KEYS, _row, _Tally, evaluate, shorten
from baselines.policies import Policy, make_policy
from formation_env.tasks import EVAL_SEEDS, get_task
from formation_env.vector import FormationVectorEnv


def _tally(rms_slot: float, collisions: float, scored: int = 10) -> _Tally:
    t = _Tally(1, 2)
    t.scored[:] = scored
    t.sq_slot[:] = rms_slot**2 * scored
    t.collisions[:] = collisions
    t.first_in[:] = 3
    return t


@pytest.mark.parametrize(
    ("rms_slot", "collisions", "success"),
    [(0.24, 0, True), (0.26, 0, False), (0.10, 1, False)],
)
def test_hold_needs_every_follower_within_tolerance_and_no_contact(rms_slot, collisions, success):
    keep = get_task("keep")  # hold_tol 0.25 m
    row = _row(keep, "p", range(1_000_000, 1_000_001), [_tally(rms_slot, collisions)], 0.1, 0.0)
    assert row["success_rate"] == float(success)
    assert row["time_to_success"] == (pytest.approx(0.3) if success else None)


def test_hold_on_a_known_good_and_a_known_bad_rollout():
    task, over = shorten(get_task("keep"), 200)
    good = evaluate(task, "expert:hybrid", 2, overrides=over)
    bad = evaluate(task, "random", 2, overrides=over)
    assert good["success_rate"] == 1.0 and good["rms_e_d"] < 0.1
    assert good["time_to_success"] is not None
    assert bad["success_rate"] == 0.0 and bad["rms_e_d"] > 1.0
    assert bad["time_to_success"] is None


def test_team_arrival_counts_the_team_not_the_leader():
    task = get_task("corridor")
    good = evaluate(task, "expert:des", 1)
    assert good["success_rate"] == 1.0 and good["collisions_per_episode"] == 0.0
    assert 0.0 < good["time_to_success"] < 100.0  # [s], within the 1000 steps
    # followers that never move: the leader reaches the goal (by step 600), the team not
    reached = []

    class Recorder:  # the env, remembering whether the leader reached the goal
        def __init__(self, env):
            self.env = env

        def reset(self, seed):
            return self.env.reset(seed=seed)

        def step(self, actions):
            out = self.env.step(actions)
            reached.append(bool(out[-1]["goal_reached"].any()))
            return out

        def close(self):
            self.env.close()

    def standing(env, seed):
        return Recorder(env), Policy("stand", lambda obs, done=None: np.zeros((*obs.shape[:2], 2)))

    task_short, over = shorten(task, 700)
    bad = evaluate(task_short, standing, 1, overrides=over, label="stand")
    assert any(reached)
    assert bad["policy"] == "stand" and bad["success_rate"] == 0.0
    assert bad["time_to_success"] is None


def test_a_labelled_spec_runs_the_spec_and_reports_the_label():
    task, over = shorten(get_task("keep"), 20)
    row = evaluate(task, "expert:lyapunov", 1, overrides=over, label="my expert")
    assert row["policy"] == "my expert"
    assert row == {**evaluate(task, "expert:lyapunov", 1, overrides=over),
                   "policy": "my expert", "seconds": row["seconds"]}  # fmt: skip


def test_metrics_equal_the_rollout_scored_by_hand():
    task, over = shorten(get_task("keep"), 120)
    row = evaluate(task, "expert:lyapunov", 3, overrides=over)
    env = FormationVectorEnv(3, **{**task.env_config(), **over})
    env, policy = make_policy("expert:lyapunov", env)
    obs, infos = env.reset(seed=EVAL_SEEDS.start)
    e_d, e_beta = [], []
    for k in range(1, 121):
        obs, *_, infos = env.step(policy.act(obs, None if k == 1 else infos["done"]))
        if k > task.score_from:
            e_d.append(infos["formation_error"][:, :, 0])
            e_beta.append(infos["formation_error"][:, :, 1])
    rms = lambda e: float(np.mean(np.sqrt(np.mean(np.square(e), axis=(0, 2)))))  # noqa: E731
    assert task.score_from == 48
    assert row["rms_e_d"] == pytest.approx(rms(np.array(e_d)), rel=1e-9)
    assert row["rms_e_beta"] == pytest.approx(rms(np.array(e_beta)), rel=1e-9)


def test_the_benchmark_scores_evaluation_seeds_only():
    task = get_task("keep")
    with pytest.raises(ValueError, match=r"eval seeds are \[1000000, 1010000\)"):
        evaluate(task, "random", 2, seed_base=0)
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        evaluate(task, "nope", 1)


def test_results_files_have_the_schema_and_merge_keeps_other_rows(tmp_path, capsys):
    argv = ["--tasks", "keep", "--policies", "random", "expert:hybrid", "--episodes", "2",
            "--max-cycles", "40", "--out", str(tmp_path), "--no-progress"]
    assert benchmark.main(argv) == 0
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [r["policy"] for r in rows] == ["random", "expert:hybrid"]
    for r in rows:
        assert tuple(r) == ROW_KEYS
        assert r["task"] == "keep" and r["version"] == 1 and r["episodes"] == 2
        assert r["seed_base"] == EVAL_SEEDS.start
        assert 0.0 <= r["success_rate"] <= 1.0 and r["rms_e_d"] >= 0.0
        assert r["command"].startswith("python -m baselines.benchmark --tasks keep")
    md = (tmp_path / "results.md").read_text()
    assert "### keep-v1" in md and "`expert:hybrid`" in md
    assert (tmp_path / "results.png").stat().st_size > 1000
    assert benchmark.main([*argv[:4], "--episodes", "1", "--max-cycles", "40", "--out",
                           str(tmp_path), "--merge", "--no-plots", "--no-progress"]) == 0
    merged = json.loads((tmp_path / "results.json").read_text())
    assert [(r["policy"], r["episodes"]) for r in merged] == [("expert:hybrid", 2),
                                                              ("random", 1)]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--tasks", "kep", "--policies", "random"], "unknown task 'kep'; known tasks: keep-v1"),
        (["--tasks", "keep", "--policies", "expert:nope"], "expert must be one of"),
        (["--tasks", "keep", "--policies", "sb3"], "known policies: 'random', 'expert:NAME'"),
        (["--tasks", "keep", "--policies", "random", "--episodes", "0"], "--episodes must be"),
    ],
)
def test_bad_arguments_exit_with_the_known_choices(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        benchmark.main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
