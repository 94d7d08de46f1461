"""Named, versioned benchmark tasks: a config, a success definition and fixed seeds.

A task is data: the :class:`~formation_env.config.FormationConfig` fields of its env,
how an episode counts as a success, which steps its metrics score, the experts that
apply, and two disjoint, fixed seed sets (training and evaluation). Episode ``seed``
of a task is ``vector_env(...).reset(seed=seed)`` (world b of a batch: ``seed + b``) of
:meth:`Task.env_config`; in ``office_random`` the seed also names the layout, so its
training and evaluation layouts are as disjoint as its seeds.

Every task is version 1:

* ``keep``: ``open``, ``table3_1`` × 5, leader ``table3_2`` (Table 3.2: 400 warm-up
  steps at (0.3, 0.05), then 600 of ``vc_wc``, ``vc_wd`` or ``vd_wd``, drawn by seed),
  leader **communicated**, ``ego_obs``. Success *hold*: after the 400-step warm-up,
  every follower's RMS distance from its slot is ≤ 0.25 m, and no robot touches
  anything. Experts: the six formation controllers.
* ``keep_measured``: the same with the leader **measured** (estimator wrappers are
  allowed). Success *hold*. Experts: the six, also fed by a filter.
* ``navigate``: ``office``, ``wedge`` × 3, ``des`` leader, communicated, ``ego_obs``,
  1500 steps. Success *team arrival* (``infos["team_arrived"]``; the episode
  terminates on it). Expert: ``des``.
* ``corridor``: ``corridor``, ``column`` × 3, ``des``, 1000 steps. *Team arrival*.
* ``obstacles``: ``obstacles`` (goal (4, 13) behind 16 seeded circles), ``wedge`` × 3,
  ``des``, 1500 steps. *Team arrival*.
* ``office_random``: ``office_random:<seed>`` (a procedural office per seed,
  :mod:`formation_env.layouts`), ``wedge`` × 3, ``des``, 1500 steps. *Team arrival*.

Every task has noise on (motion and sensors, the env's defaults). Seeds:
:data:`TRAIN_SEEDS` = [0, 10⁶) for training, :data:`EVAL_SEEDS` = [10⁶, 10⁶ + 10⁴) for
evaluation (a benchmark reports episodes ``EVAL_SEEDS[0] + i``, i = 0 … n − 1).

Metrics (the benchmark's, over the *scored* steps: from ``score_from`` to the
episode's end; the followers only unless said otherwise):

* ``success_rate``: the share of episodes that succeed;
* ``rms_e_d``, ``rms_e_beta``: RMS over followers and scored steps of e_d [m] and
  e_β [rad], averaged over episodes;
* ``collisions_per_episode``: contact onsets of every robot, the leader included;
* ``time_to_success`` [s]: team arrival: the time of arrival; hold: the first time
  every follower is within ``hold_tol`` of its slot; the mean over the successful
  episodes, None when none succeeded;
* ``rms_vdot``: RMS of the followers' dv/dt over the scored steps [m/s²].

Bump a task's version when its config, success or seeds change; results of two
versions are not comparable.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

__all__ = [
    "EVAL_SEEDS",
    "FORMATION_EXPERTS",
    "SUCCESS",
    "TASKS",
    "TRAIN_SEEDS",
    "Task",
    "get_task",
    "task_names",
    "training_task",
]

#: Seeds of training episodes (and of ``office_random``'s training layouts).
TRAIN_SEEDS = range(0, 1_000_000)
#: Seeds of evaluation episodes (and of ``office_random``'s test layouts).
EVAL_SEEDS = range(1_000_000, 1_010_000)
#: Success definitions: name → what it means.
SUCCESS: Mapping[str, str] = MappingProxyType(
    {
        "hold": "no contact, and after score_from every follower's RMS slot distance <= hold_tol",
        "team_arrival": "team arrival (infos['team_arrived']) before the episode's step limit",
    }
)
#: The formation controllers of Chapter 3 and the two hybrids.
FORMATION_EXPERTS: tuple[str, ...] = (
    "approx_linearization",
    "lyapunov",
    "static_fl",
    "dynamic_fl",
    "hybrid",
    "blended_hybrid",
)


def _frozen(d: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(d))


@dataclass(frozen=True, kw_only=True)
class Task:
    """One benchmark task (see the module docstring's table).

    Attributes:
        name: The task's name.
        version: Bumped when config, success or seeds change.
        description: One line for tables.
        config: FormationConfig fields of its env (read-only).
        success: A key of :data:`SUCCESS`.
        score_from: Steps before this one are not scored (warm-up) [steps].
        hold_tol: Slot distance of ``"hold"`` [m].
        experts: Names of the experts (``controllers.expert_policy``) that apply.
        estimators: Whether a policy may wrap the env in an estimator of the leader.
        procedural: A map family (``"office_random"``): the scenario of episode
            ``seed`` is ``f"{procedural}:{seed}"``; None for a fixed map.
        train_seeds: Seeds (and layouts) of training episodes.
        eval_seeds: Seeds (and layouts) of evaluation episodes, disjoint from them.
    """

    name: str
    version: int
    description: str
    config: Mapping[str, Any] = field(default_factory=dict)
    success: str = "team_arrival"
    score_from: int = 0
    hold_tol: float = 0.25  # [m]
    experts: tuple[str, ...] = ("des",)
    estimators: bool = False
    procedural: str | None = None
    train_seeds: range = TRAIN_SEEDS
    eval_seeds: range = EVAL_SEEDS

    def __post_init__(self) -> None:
        if self.success not in SUCCESS:
            raise ValueError(f"Task.success must be one of {list(SUCCESS)}, got {self.success!r}")
        a, b = self.train_seeds, self.eval_seeds
        if a.step != 1 or b.step != 1 or max(a.start, b.start) < min(a.stop, b.stop):
            raise ValueError(
                f"task {self.name!r}: training seeds [{a.start}, {a.stop}) and evaluation "
                f"seeds [{b.start}, {b.stop}) must be disjoint ranges of step 1"
            )
        object.__setattr__(self, "config", _frozen(self.config))

    @property
    def id(self) -> str:
        """``name-v<version>``, as results name the task."""
        return f"{self.name}-v{self.version}"

    def env_config(self, seed: int | None = None) -> dict[str, Any]:
        """FormationConfig fields of the task's env; of episode ``seed``'s layout when
        the task is procedural (``seed`` is then required).

        Raises:
            ValueError: a procedural task without a seed, or a negative seed.
        """
        cfg = dict(self.config)
        if self.procedural is not None:
            if seed is None or isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(
                    f"task {self.name!r} draws a layout per episode: env_config needs the "
                    f"episode seed (an int >= 0), got {seed!r}"
                )
            cfg["scenario"] = f"{self.procedural}:{seed}"
        return cfg

    def seeds(self, split: str, n: int, start: int | None = None) -> range:
        """``n`` consecutive seeds of ``split`` (``"train"`` or ``"eval"``) from ``start``
        (default: the split's first).

        Raises:
            ValueError: an unknown split, or seeds outside it.
        """
        if split not in ("train", "eval"):
            raise ValueError(f"split must be 'train' or 'eval', got {split!r}")
        pool = self.train_seeds if split == "train" else self.eval_seeds
        first = pool.start if start is None else start
        if n < 0 or first < pool.start or first + n > pool.stop:
            raise ValueError(
                f"task {self.name!r}: {split} seeds are [{pool.start}, {pool.stop}); "
                f"{n} episodes from seed {first} leave them"
            )
        return range(first, first + n)


_KEEP = {
    "scenario": "open",
    "formation": "table3_1",
    "leader": "table3_2",
    "warmup_steps": 400,
    "max_cycles": 1000,
    "ego_obs": True,
}
_TEAM = {"leader": "des", "leader_info": "communicated", "ego_obs": True}


def _keep(name: str, description: str, leader_info: str, **fields: Any) -> Task:
    """A Table 3.2 task: the five followers of table3_1 hold their slots from step 400."""
    return Task(
        name=name,
        version=1,
        description=description,
        config={**_KEEP, "leader_info": leader_info},
        success="hold",
        score_from=400,
        experts=FORMATION_EXPERTS,
        **fields,
    )


def _team(name: str, description: str, scenario: str | None, formation: str, **fields: Any) -> Task:
    """A Chapter 5 task: a team of 3 in ``formation`` behind the communicated des leader
    arrives on map ``scenario`` (None: the task's ``procedural`` family)."""
    at = {} if scenario is None else {"scenario": scenario}
    config = {**_TEAM, **at, "formation": formation, "n_followers": 3}
    return Task(name=name, version=1, description=description, config=config, **fields)


#: Every task by name.
TASKS: Mapping[str, Task] = MappingProxyType(
    {
        t.name: t
        for t in (
            _keep(
                "keep", "Table 3.2: 5 followers hold table3_1, leader communicated", "communicated"
            ),
            _keep(
                "keep_measured",
                "Table 3.2 with the leader measured only (estimators allowed)",
                "measured",
                estimators=True,
            ),
            _team(
                "navigate", "office: a wedge of 3 arrives with the des leader", "office", "wedge"
            ),
            _team(
                "corridor", "corridor: a column of 3 along 21 m of corridor", "corridor", "column"
            ),
            _team(
                "obstacles",
                "a wedge of 3 to the goal behind 16 seeded circles",
                "obstacles",
                "wedge",
            ),
            _team(
                "office_random",
                "a procedural office per seed; disjoint train/test layouts",
                None,
                "wedge",
                procedural="office_random",
            ),
        )
    }
)


def task_names() -> tuple[str, ...]:
    """Names of :data:`TASKS`."""
    return tuple(TASKS)


def get_task(name: str) -> Task:
    """The task ``name`` (``"keep"``; ``"keep-v1"`` names a version and checks it).

    Raises:
        ValueError: an unknown task or version, listing the known ones.
    """
    base, sep, ver = name.partition("-v") if isinstance(name, str) else (name, "", "")
    task = TASKS.get(base) if isinstance(base, str) else None
    if task is None or (sep and ver != str(task.version)):
        known = ", ".join(t.id for t in TASKS.values())
        raise ValueError(f"unknown task {name!r}; known tasks: {known}")
    return task


def training_task(name: str) -> Task:
    """:func:`get_task`, for a training script: a task with one fixed map.

    Raises:
        ValueError: an unknown task (listing the known ones), or one that draws a map
            per episode (``office_random``).
    """
    task = get_task(name)
    if task.procedural:
        raise ValueError(f"task {task.name!r} draws a map per episode; train on a fixed-map task")
    return task
