"""Benchmark tasks: valid configs, fixed disjoint seeds, names with versions, errors."""

from __future__ import annotations

import pytest

from formation_env.config import FormationConfig
from formation_env.tasks import EVAL_SEEDS, SUCCESS, TASKS, TRAIN_SEEDS, Task, get_task


def test_the_issue_tasks_exist_and_each_config_builds_its_env() -> None:
    assert set(TASKS) == {"keep", "keep_measured", "navigate", "corridor", "obstacles",
                          "office_random"}
    for task in TASKS.values():
        cfg = FormationConfig(**task.env_config(task.eval_seeds.start))
        assert task.success in SUCCESS
        assert cfg.episode_cycles > task.score_from
    assert TASKS["keep"].config["leader_info"] == "communicated"
    assert TASKS["keep_measured"].config["leader_info"] == "measured"
    assert TASKS["keep_measured"].estimators and not TASKS["keep"].estimators
    assert TASKS["navigate"].config["scenario"] == "office"


def test_training_and_evaluation_seeds_are_disjoint_and_fixed() -> None:
    assert max(TRAIN_SEEDS) < min(EVAL_SEEDS)
    for task in TASKS.values():
        train, test = task.train_seeds, task.eval_seeds
        assert not set(range(train.stop - 10, train.stop)) & set(test)
        assert max(train.start, test.start) >= min(train.stop, test.stop)
        assert task.seeds("eval", 3) == range(EVAL_SEEDS.start, EVAL_SEEDS.start + 3)
        assert task.seeds("train", 2, 5) == range(5, 7)


@pytest.mark.parametrize(
    ("split", "n", "start"),
    [("eval", 2, 0), ("eval", 2, EVAL_SEEDS.stop - 1), ("train", 2, EVAL_SEEDS.start),
     ("train", -1, 0)],
)
def test_seeds_outside_the_split_are_refused(split, n, start) -> None:
    with pytest.raises(ValueError, match=f"{split} seeds are"):
        TASKS["keep"].seeds(split, n, start)


def test_overlapping_seed_sets_and_unknown_success_are_refused() -> None:
    with pytest.raises(ValueError, match="must be disjoint"):
        Task(name="x", version=1, description="", train_seeds=range(0, 10),
             eval_seeds=range(5, 20))
    with pytest.raises(ValueError, match=r"Task.success must be one of \['hold', 'team_arrival'\]"):
        Task(name="x", version=1, description="", success="arrive")
    with pytest.raises(ValueError, match="split must be 'train' or 'eval', got 'test'"):
        TASKS["keep"].seeds("test", 1)


def test_office_random_draws_its_layout_from_the_episode_seed() -> None:
    task = TASKS["office_random"]
    assert task.env_config(7)["scenario"] == "office_random:7"
    train = {task.env_config(s)["scenario"] for s in task.seeds("train", 20)}
    test = {task.env_config(s)["scenario"] for s in task.seeds("eval", 20)}
    assert len(train) == len(test) == 20 and not train & test
    for bad in (None, -1, 1.5, True):
        with pytest.raises(ValueError, match="env_config needs the episode seed"):
            task.env_config(bad)


def test_names_take_an_optional_version_and_unknown_ones_list_the_known() -> None:
    assert get_task("keep") is get_task("keep-v1") is TASKS["keep"]
    assert TASKS["keep"].id == "keep-v1"
    for bad in ("kep", "keep-v2", "keep-v"):
        with pytest.raises(ValueError, match=r"unknown task .*; known tasks: keep-v1, "
                           r"keep_measured-v1, navigate-v1, corridor-v1, obstacles-v1, "
                           r"office_random-v1"):
            get_task(bad)


def test_task_configs_are_read_only() -> None:
    with pytest.raises(TypeError):
        TASKS["keep"].config["leader"] = "stop"  # type: ignore[index]
    cfg = TASKS["keep"].env_config()
    cfg["leader"] = "stop"
    assert TASKS["keep"].config["leader"] == "table3_2"


def test_a_training_script_gets_only_fixed_map_tasks() -> None:
    from formation_env.tasks import training_task

    assert training_task("keep").name == "keep"
    with pytest.raises(ValueError, match="draws a map per episode"):
        training_task("office_random")
    with pytest.raises(ValueError, match="known tasks: keep-v1"):
        training_task("kept")
