"""Hypothesis strategies of formation-env inputs, and the checks a correct env passes on them.

Shared by the property suite (``tests/formation_env/test_properties.py``) and the fuzzer
(``benchmarks/fuzz.py``): one definition of each input space and of each property, so
the fuzzer's counts are counts of the very properties the suite asserts. It lives in
``tests/`` because it needs hypothesis (the ``dev`` extra), which the installed packages
do not; the fuzzer puts this folder on ``sys.path``.

Five input spaces:

- :func:`config_cases`: keyword overrides of :class:`~formation_env.FormationConfig`
  (its sub-configs as :class:`Sub`, built inside the check), valid or broken;
- :func:`wall_cases`: robot, slip and ``dt`` configs on the maps with walls, every
  robot driven at full speed into them;
- :func:`action_cases`: the actions dict of a parallel env, one agent's entry or the
  dict itself wrong, or none;
- :func:`reset_cases`: seeds of every type and size, and options;
- :func:`filter_cases`: a leader-state filter, its initial belief and up to 40
  predicts and updates (measurements of a leader moving as the model says, ones that
  fit no trajectory, and ones far beyond any prediction).

Each ``run_*`` function takes a case and returns ``"error"`` (the input was rejected
with a ``ValueError``/``TypeError`` naming the field, argument or agent) or ``"ran"`` (a
valid run: finite observations inside the observation space, no robot in a wall or an
obstacle, no wall crossed between two steps; finite, symmetric positive definite
beliefs). A violated property raises ``AssertionError``; any other exception is a
failure as well.
"""

from __future__ import annotations

import math
import pickle
import re
import types
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import estimators
import formation_env
from estimators.models import LeaderNoise, measurement_model, process_model
from formation_env import (
    CommConfig,
    MotionNoise,
    RewardConfig,
    RobotConfig,
    SensorNoise,
    SonarConfig,
)
from formation_env.formations import SHAPES
from formation_env.world import MAPS

#: Longest error message taken as clear (a message must fit on a screen, whatever the input).
MAX_MESSAGE = 1000
#: A robot's centre may sit this far inside its radius of a wall or circle (rounding) [m].
PENETRATION_TOL = 1e-6

# ---------------------------------------------------------------------------- checks


def _mentions(message: str, name: str) -> bool:
    """Whether ``message`` names ``name`` as a word (``dt`` in ``FormationConfig.dt:``, not
    in ``width``), or as a quoted name (``'follower_1'``, not ``'follower_10'``)."""
    if name.startswith("'"):
        return name in message
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", message) is not None


def assert_clear(err: BaseException, names: Iterable[str]) -> None:
    """``err`` is a ValueError/TypeError whose one short message names one of ``names``."""
    names = sorted(set(names))
    assert isinstance(err, (ValueError, TypeError)), f"{type(err).__name__}: {err}"
    msg = str(err)
    assert len(msg) <= MAX_MESSAGE, f"message of {len(msg)} characters: {msg[:300]}..."
    assert any(_mentions(msg, n) for n in names), f"message names none of {names}: {msg}"


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments a-b, broadcast over (..., 2)."""
    e = b - a
    u = np.clip(np.sum((p - a) * e, -1) / np.maximum(np.sum(e * e, -1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(a + u[..., None] * e - p, axis=-1)


def _crosses(p: np.ndarray, q: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Whether each straight path p -> q (n, 2) crosses or touches a wall of seg (S, 4)."""
    a, b, c, d = p[:, None], q[:, None], seg[None, :, :2], seg[None, :, 2:]

    def side(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        cross = (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (
            w[..., 0] - u[..., 0]
        )
        return np.sign(cross)

    proper = (side(a, b, c) * side(a, b, d) < 0) & (side(c, d, a) * side(c, d, b) < 0)
    touch = np.minimum(
        np.minimum(_point_segment(a, c, d), _point_segment(b, c, d)),
        np.minimum(_point_segment(c, a, b), _point_segment(d, a, b)),
    )
    return np.any(proper | (touch < 1e-9), axis=-1)


def assert_free(sim: Any, worlds: np.ndarray | None = None) -> None:
    """No robot of ``worlds`` (all) overlaps a wall, a circle or leaves the bounds."""
    worlds = np.arange(sim.B) if worlds is None else worlds
    r = sim.config.robot.radius
    xy = sim.pose[worlds, :, :2]
    assert np.isfinite(sim.pose[worlds]).all(), "non-finite pose"
    if len(sim.segments):
        seg = sim.segments
        gap = _point_segment(xy[..., None, :], seg[:, :2], seg[:, 2:]).min(axis=-1)
        worst = float(r - gap.min())
        assert worst < PENETRATION_TOL, f"a robot is {worst:.3g} m inside a wall"
    c = sim.circles[worlds]
    if c.shape[1]:
        gap = np.linalg.norm(xy[:, :, None] - c[:, None, :, :2], axis=-1) - c[:, None, :, 2]
        worst = float(r - gap.min())
        assert worst < PENETRATION_TOL, f"a robot is {worst:.3g} m inside a circle"
    if sim.world.bounds is not None:
        x0, x1, y0, y1 = sim.world.bounds
        assert (xy[..., 0] >= x0).all() and (xy[..., 0] <= x1).all(), "outside the bounds"
        assert (xy[..., 1] >= y0).all() and (xy[..., 1] <= y1).all(), "outside the bounds"


def assert_no_crossing(sim: Any, before: np.ndarray, worlds: np.ndarray) -> None:
    """No robot of ``worlds`` crossed a wall or entered a circle on its way from ``before``."""
    p = before[worlds, :, :2].reshape(-1, 2)
    q = sim.pose[worlds, :, :2].reshape(-1, 2)
    if len(sim.segments):
        assert not _crosses(p, q, sim.segments).any(), "a robot crossed a wall"
    c = sim.circles[worlds]
    if c.shape[1]:
        a, b = before[worlds, :, None, :2], sim.pose[worlds, :, None, :2]
        dist = _point_segment(c[:, None, :, :2], a, b)
        assert not (dist < c[:, None, :, 2]).any(), "a robot passed through a circle"


def assert_obs(obs: np.ndarray, space: Any, who: str) -> None:
    """A finite observation inside its space (dtype, shape, bounds)."""
    assert np.isfinite(obs).all(), f"{who}: non-finite observation {obs}"
    if not space.contains(obs):
        out = np.flatnonzero((obs < space.low) | (obs > space.high))
        assert space.contains(obs), (
            f"{who}: observation outside its space (dtype {obs.dtype}, shape {obs.shape}); "
            f"entries {out.tolist()} = {obs[out].tolist()}, bounds "
            f"{space.low[out].tolist()} .. {space.high[out].tolist()}"
        )


def assert_parallel_output(env: Any, obs: dict, infos: dict, rewards: dict | None = None) -> None:
    """A parallel env's step or reset output: observations, rewards, expert actions."""
    for agent, row in obs.items():
        assert_obs(row, env.observation_space(agent), agent)
    for agent, rew in (rewards or {}).items():
        assert math.isfinite(rew), f"{agent}: reward {rew}"
    for agent, info in infos.items():
        if "expert_action" in info:
            assert np.isfinite(info["expert_action"]).all(), f"{agent}: {info['expert_action']}"


def snapshot(env: Any) -> Any:
    """Everything an env holds, as a comparable tree: arrays by dtype, shape and bytes,
    generators by state, seed streams by entropy and children, every object by its
    attributes (shared objects and cycles by their first path); sets sorted, so that
    equal states compare equal whatever their hash order."""
    seen: dict[int, int] = {}
    keep: list[Any] = []  # holds what was visited, so that no id is reused

    def walk(x: Any) -> Any:
        if x is None or isinstance(x, (bool, int, str, bytes, complex)):
            return x
        if isinstance(x, float):
            return ("float", x.hex())
        if id(x) in seen:
            return ("ref", seen[id(x)])
        seen[id(x)] = len(seen)
        keep.append(x)
        if isinstance(x, np.ndarray):
            return ("nd", x.dtype.str, x.shape, np.ascontiguousarray(x).tobytes())
        if isinstance(x, np.generic):
            return ("np", x.dtype.str, x.tobytes())
        if isinstance(x, np.random.Generator):
            return ("rng", walk(x.bit_generator.state))
        if isinstance(x, np.random.SeedSequence):
            return ("seq", x.entropy, x.spawn_key, x.pool_size, x.n_children_spawned)
        if isinstance(x, dict):
            items = sorted(x.items(), key=lambda kv: repr(kv[0]))
            return ("dict", [(walk(k), walk(v)) for k, v in items])
        if isinstance(x, (list, tuple)):
            return (type(x).__name__, [walk(v) for v in x])
        if isinstance(x, (set, frozenset)):
            return ("set", sorted((walk(v) for v in x), key=repr))
        if isinstance(x, (type, types.FunctionType, types.ModuleType)) or hasattr(x, "py_func"):
            return ("name", getattr(x, "__module__", ""), getattr(x, "__qualname__", repr(x)))
        state = getattr(x, "__dict__", None)
        if state is not None:
            if hasattr(type(x), "__getstate__") and type(x).__getstate__ is not object.__getstate__:
                state = x.__getstate__()
            return (type(x).__qualname__, walk(state))
        return (type(x).__qualname__, pickle.dumps(x))

    return walk(env)


# ---------------------------------------------------------------------------- values

#: Values no numeric, flag or name field takes.
JUNK: tuple[Any, ...] = (
    None,
    "1",
    b"1",
    True,
    False,
    math.nan,
    math.inf,
    -math.inf,
    -1,
    -1e-300,
    0,
    -0.0,
    1e300,
    1e39,
    2**63,
    10**400,
    1 + 0j,
    np.float64(math.nan),
    np.int64(-5),
    np.array([0.5, 0.5]),
    [],
    {},
    (1, 2),
    Fraction(1, 3),
)
#: Numbers at and past the edges of what a config takes.
EDGES: tuple[Any, ...] = (
    1e5,
    1e5 + 1,
    5e-324,
    1e-300,
    2**62,
    2**62 + 1,
    10**9,
    np.float32(0.25),
    np.float64(0.25),
    np.int32(2),
    np.uint64(2**64 - 1),
)


def junk() -> st.SearchStrategy[Any]:
    """A value that no field takes, or an edge of one."""
    return st.sampled_from(JUNK + EDGES)


def reals(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@dataclass(frozen=True)
class Sub:
    """A sub-config (or other dataclass) to build inside the check: ``cls(**kwargs)``."""

    cls: type
    kwargs: dict[str, Any] = field(default_factory=dict)

    def build(self) -> Any:
        return self.cls(**self.kwargs)

    def names(self) -> set[str]:
        return {self.cls.__name__, *self.kwargs}


def _sub(cls: type, valid: dict[str, st.SearchStrategy[Any]], bad: bool) -> st.SearchStrategy[Sub]:
    """Some fields of ``cls`` set to valid values or, with ``bad``, to any value."""
    fields = {k: (st.one_of(v, junk()) if bad else v) for k, v in valid.items()}
    return st.fixed_dictionaries({}, optional=fields).map(lambda kw: Sub(cls, kw))


SUB_FIELDS: dict[type, dict[str, st.SearchStrategy[Any]]] = {
    RobotConfig: {
        "v_max": reals(0.05, 6.0),
        "w_max": reals(0.05, 6.0),
        "a_max": reals(0.05, 60.0),
        "alpha_max": reals(0.05, 60.0),
        "radius": reals(0.1, 0.6),
        "length": reals(0.1, 1.0),
        "width": reals(0.1, 1.0),
    },
    SonarConfig: {
        "cone_width": reals(0.0, 2 * math.pi),
        "rays_per_cone": st.integers(1, 8),
        "min_range": reals(0.01, 1.0),
        "max_range": reals(1.0, 12.0),
    },
    MotionNoise: {"v_std": reals(0.0, 1.0), "w_std": reals(0.0, 1.0)},
    SensorNoise: {
        "sonar_std": reals(0.0, 0.5),
        "sonar_rel_std": reals(0.0, 0.5),
        "range_std": reals(0.0, 1.0),
        "bearing_std": reals(0.0, 1.0),
        "orientation_std": reals(0.0, 1.0),
        "pose_xy_std": reals(0.0, 1.0),
        "pose_theta_std": reals(0.0, 1.0),
    },
    CommConfig: {
        "delay": st.integers(0, 20),
        "dropout": reals(0.0, 0.99),
        "pos_std": reals(0.0, 1.0),
        "theta_std": reals(0.0, 1.0),
        "v_std": reals(0.0, 1.0),
        "w_std": reals(0.0, 1.0),
        "acc_std": reals(0.0, 1.0),
    },
    RewardConfig: {
        "w_d": reals(0.0, 1e5),
        "w_beta": reals(0.0, 1e5),
        "w_theta": reals(0.0, 1e5),
        "w_collision": reals(0.0, 1e5),
        "w_rate": reals(0.0, 1e5),
        "w_progress": reals(0.0, 1e5),
        "goal_bonus": reals(0.0, 1e5),
    },
}


# -- leader callables: batched (state (B, 5), t (B,)) -> (v, omega) -----------------


def lead_constant(state: np.ndarray, t: np.ndarray) -> Any:
    return 0.3, 0.05


def lead_rows(state: np.ndarray, t: np.ndarray) -> Any:
    return np.tile([0.4, -0.1], (len(t), 1))


def lead_arrays(state: np.ndarray, t: np.ndarray) -> Any:
    return np.full(len(t), 0.2), np.sin(t)


def lead_huge(state: np.ndarray, t: np.ndarray) -> Any:
    return 1e300, -1e300


def lead_none(state: np.ndarray, t: np.ndarray) -> Any:
    return None


def lead_scalar(state: np.ndarray, t: np.ndarray) -> Any:
    return 0.3


def lead_nan(state: np.ndarray, t: np.ndarray) -> Any:
    return math.nan, 0.0


def lead_long(state: np.ndarray, t: np.ndarray) -> Any:
    return np.zeros(len(t) + 1), np.zeros(len(t) + 1)


def lead_complex(state: np.ndarray, t: np.ndarray) -> Any:
    return 1j, 0.0


#: Leader callables whose returns are valid.
GOOD_LEADERS = (lead_constant, lead_rows, lead_arrays, lead_huge)
#: Leader callables whose returns the env must reject, naming the leader policy.
BAD_LEADERS = (lead_none, lead_scalar, lead_nan, lead_long, lead_complex)
#: Scripted leaders that cost little per reset (``des`` plans: drawn less often).
CHEAP_LEADERS = ("stop", "vc_wc", "vd_wc", "vc_wd", "vd_wd", "mix", "random", "route", "agent")


# ---------------------------------------------------------------------------- configs


@dataclass(frozen=True)
class ConfigCase:
    """Overrides of a config (sub-configs as :class:`Sub`) and how to run it."""

    overrides: dict[str, Any]
    seed: int
    steps: int
    vector: int  # 0: the parallel env; B > 0: the vector env with B worlds
    full_speed: bool  # drive the agents at full speed (into walls) rather than at random

    def names(self) -> set[str]:
        """Every name an error about this case may cite."""
        out = set(self.overrides)
        for v in self.overrides.values():
            if isinstance(v, Sub):
                out |= v.names()
        return out


def _slot_lists() -> st.SearchStrategy[Any]:
    slot2 = st.tuples(reals(0.7, 8.0), reals(-10.0, 10.0))
    slot3 = st.tuples(reals(0.7, 8.0), reals(-10.0, 10.0), reals(-10.0, 10.0))
    return st.one_of(
        st.lists(slot2, min_size=1, max_size=6),
        st.lists(slot3, min_size=1, max_size=6),
        st.lists(slot2, min_size=1, max_size=6).map(np.array),
    )


BAD_FORMATIONS: tuple[Any, ...] = (
    "circle",
    [],
    [[1.0]],
    [[1.0, 0.0, 0.0, 0.0]],
    [[1.0, 0.0], [2.0]],
    [[-1.0, 0.0]],
    [[0.0, 0.0]],
    [[math.nan, 0.0]],
    [[1.0, math.inf]],
    [[1e39, 0.0]],
    [[10**400, 0.0]],
    [[1.0, 1e300]],
    [["a", "b"]],
    np.zeros((2, 2, 2)),
    [[1.5, 0.0]] * 1001,
    [[-1.0, 0.0]] * 500,
    [[1.0, 0.0], [1.0, 0.0]],
)


@st.composite
def config_cases(draw: st.DrawFn, heavy: bool = False) -> ConfigCase:
    """A config to build, reset and step: valid, with one broken field, or anything.

    Args:
        heavy: Also draw costly configs (up to 40 followers, ``des`` leaders and
            experts, long sonar cones), for the fuzzer.
    """
    mode = draw(st.sampled_from(["valid", "valid", "one_bad", "any"]))
    bad = mode == "any"
    n_max = 40 if heavy else 6

    def pick(valid: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
        return st.one_of(valid, junk()) if bad else valid

    leaders = [*CHEAP_LEADERS, None, *GOOD_LEADERS, *BAD_LEADERS]
    if heavy:
        leaders += ["des"]
    valid: dict[str, st.SearchStrategy[Any]] = {
        "scenario": st.sampled_from(MAPS),
        "formation": st.one_of(st.sampled_from(SHAPES), _slot_lists()),
        "n_followers": st.integers(1, n_max),
        "spacing": reals(0.3, 3.0),
        "leader": st.sampled_from(leaders),
        "leader_info": st.sampled_from(["measured", "communicated"]),
        "dt": st.one_of(reals(0.01, 1.0), st.sampled_from([0.1, 0.5, 1.0])),
        "max_cycles": st.integers(1, 6),
        "warmup_steps": st.integers(0, 4),
        "motion_noise": st.one_of(st.booleans(), _sub(MotionNoise, SUB_FIELDS[MotionNoise], bad)),
        "sensor_noise": st.one_of(st.booleans(), _sub(SensorNoise, SUB_FIELDS[SensorNoise], bad)),
        "spawn_xy_std": reals(0.0, 1.5),
        "spawn_theta_std": reals(0.0, 3.0),
        "spawn_max_tries": st.integers(1, 300),
        "goal_radius": reals(0.1, 3.0),
        "terminate_on_collision": st.sampled_from([False, True, np.bool_(True)]),
        "terminate_on_arrival": st.sampled_from([True, False, np.bool_(False)]),
        "expert": st.sampled_from(
            [None, "lyapunov", "static_fl", "dynamic_fl", "blended_hybrid"]
            + (["approx_linearization", "hybrid", "des"] if heavy else [])
        ),
        "robot": _sub(RobotConfig, SUB_FIELDS[RobotConfig], bad),
        "sonar": _sub(SonarConfig, SUB_FIELDS[SonarConfig], bad),
        "comm": _sub(CommConfig, SUB_FIELDS[CommConfig], bad),
        "reward": _sub(RewardConfig, SUB_FIELDS[RewardConfig], bad),
    }
    chosen = draw(st.sets(st.sampled_from(sorted(valid)), max_size=10))
    overrides = {k: draw(pick(valid[k])) for k in sorted(chosen)}
    if mode == "valid":
        form = overrides.get("formation")
        if form is not None and not isinstance(form, str):
            overrides.pop("n_followers", None)  # a slot list sets the count itself
        if draw(st.booleans()):  # a hierarchy: each follower's leader comes before it
            n = len(form) if form is not None and not isinstance(form, str) else None
            n = n or overrides.get("n_followers", 5)
            overrides["leader_ids"] = [draw(st.integers(0, k)) for k in range(n)]
    elif mode == "one_bad":
        key = draw(st.sampled_from([*sorted(valid), "leader_ids", "formation", "bogus_field"]))
        if key == "formation":
            value: Any = draw(st.sampled_from(BAD_FORMATIONS))
        elif key == "leader_ids":
            value = draw(st.sampled_from([[0, 5], [1], ["0"], [0.0], 3, [-1], [0, 0, 0, 0, 9]]))
        elif key in SUB_FIELDS_OF:
            value = draw(st.one_of(junk(), _sub(SUB_FIELDS_OF[key], _sub_fields(key), True)))
        else:
            value = draw(junk())
        overrides[key] = value
    elif draw(st.booleans()):
        overrides["leader_ids"] = draw(st.one_of(junk(), st.lists(st.integers(-1, 6), max_size=7)))
    return ConfigCase(
        overrides=overrides,
        seed=draw(st.integers(0, 2**32)),
        steps=draw(st.integers(1, 4)),
        vector=draw(st.sampled_from([0, 0, 2])),
        full_speed=draw(st.booleans()),
    )


SUB_FIELDS_OF: dict[str, type] = {
    "robot": RobotConfig,
    "sonar": SonarConfig,
    "comm": CommConfig,
    "reward": RewardConfig,
    "motion_noise": MotionNoise,
    "sensor_noise": SensorNoise,
}


def _sub_fields(key: str) -> dict[str, st.SearchStrategy[Any]]:
    return SUB_FIELDS[SUB_FIELDS_OF[key]]


def build_overrides(case: ConfigCase) -> dict[str, Any]:
    """The case's overrides with every :class:`Sub` built (which may raise)."""
    return {k: v.build() if isinstance(v, Sub) else v for k, v in case.overrides.items()}


def _drive(rng: np.random.Generator, shape: tuple[int, ...], full_speed: bool) -> np.ndarray:
    """Normalized actions: full speed ahead, turning at random, or anything in [-1, 1]."""
    acts = rng.uniform(-1.0, 1.0, shape)
    if full_speed:
        acts[..., 0] = 1.0
    return acts


def run_config(case: ConfigCase) -> str:
    """Build the case's env, reset and step it; check the outcome (see the module doc)."""
    names = case.names()
    try:
        overrides = build_overrides(case)
        if case.vector:
            env: Any = formation_env.vector_env(case.vector, **overrides)
        else:
            env = formation_env.parallel_env(**overrides)
    except (ValueError, TypeError) as err:
        assert_clear(err, names)
        return "error"
    agents = env.agents if case.vector else env.possible_agents
    try:
        obs, infos = env.reset(seed=case.seed)
    except (ValueError, TypeError) as err:  # the formation does not fit, the leader cannot start
        assert_clear(err, names | set(agents))
        return "error"
    if case.vector:
        return _run_vector(env, case, obs, infos)
    assert_parallel_output(env, obs, infos)
    assert_free(env.sim)
    rng = np.random.default_rng(case.seed)
    for _ in range(case.steps):
        before, pose = snapshot(env), env.sim.pose.copy()
        acts = _drive(rng, (len(env.agents), 2), case.full_speed)
        try:
            obs, rewards, _, _, infos = env.step(dict(zip(env.agents, acts)))
        except (ValueError, TypeError) as err:  # a leader callable's bad return
            assert_clear(err, {"leader"})
            assert snapshot(env) == before, "a rejected step changed the env"
            return "error"
        assert_parallel_output(env, obs, infos, rewards)
        assert_free(env.sim)
        assert_no_crossing(env.sim, pose, np.arange(1))
        if not env.agents:
            break
    return "ran"


def _run_vector(env: Any, case: ConfigCase, obs: np.ndarray, infos: dict) -> str:
    space = env.single_observation_space
    for b in range(env.num_envs):
        for a, row in enumerate(obs[b]):
            assert_obs(row, space, f"world {b} {env.agents[a]}")
    assert_free(env.sim)
    rng = np.random.default_rng(case.seed)
    for _ in range(case.steps):
        pose = env.sim.pose.copy()
        acts = _drive(rng, (env.num_envs, env.num_agents, 2), case.full_speed)
        try:
            obs, rewards, _, _, infos = env.step(acts)
        except (ValueError, TypeError) as err:  # a bad leader return, a failed auto-reset
            assert_clear(err, {"leader", *env.agents})
            return "error"
        for b in range(env.num_envs):
            for a, row in enumerate(obs[b]):
                assert_obs(row, space, f"world {b} {env.agents[a]}")
        assert np.isfinite(rewards).all(), f"rewards {rewards}"
        if "expert_action" in infos:
            assert np.isfinite(infos["expert_action"]).all()
        assert_free(env.sim)
        assert_no_crossing(env.sim, pose, np.flatnonzero(~infos["done"]))
    return "ran"


# ---------------------------------------------------------------------------- walls


@dataclass(frozen=True)
class WallCase:
    """Every robot driven at full speed with random turns, on a map with walls, for
    ``steps`` periods: the config's robot, slip and ``dt`` decide how far a period goes."""

    overrides: dict[str, Any]
    seed: int
    steps: int


@st.composite
def wall_cases(draw: st.DrawFn) -> WallCase:
    scenario = draw(st.sampled_from(["corridor", "office", "obstacles"]))
    robot = {k: draw(v) for k, v in SUB_FIELDS[RobotConfig].items() if draw(st.booleans())}
    overrides: dict[str, Any] = {
        "scenario": scenario,
        "formation": "column" if scenario == "corridor" else draw(st.sampled_from(SHAPES[1:])),
        "n_followers": draw(st.integers(1, 4)),
        "leader": "agent",
        "dt": draw(st.one_of(reals(0.05, 1.0), st.sampled_from([0.5, 1.0]))),
        "max_cycles": 10**6,
        "robot": Sub(RobotConfig, robot),
        "motion_noise": draw(
            st.one_of(st.booleans(), _sub(MotionNoise, SUB_FIELDS[MotionNoise], False))
        ),
    }
    return WallCase(overrides, draw(st.integers(0, 2**32)), draw(st.integers(10, 30)))


def run_walls(case: WallCase) -> str:
    """Drive three worlds into the walls: no robot inside a wall or circle after any
    step, none crossing one during it; the robots do move."""
    names = {*case.overrides, *case.overrides["robot"].names()}
    try:
        env = formation_env.vector_env(3, **build_overrides(case))  # type: ignore[arg-type]
        env.reset(seed=case.seed)
    except (ValueError, TypeError) as err:  # a period too long for the sub-steps; no fit
        assert_clear(err, names | set(formation_env.FormationConfig.field_names()))
        return "error"
    sim, rng = env.sim, np.random.default_rng(case.seed)
    acts = np.ones((3, env.num_agents, 2))
    assert_free(sim)
    for k in range(case.steps):
        if k % 5 == 0:
            acts[..., 1] = rng.uniform(-1.0, 1.0, acts.shape[:2])
        before = sim.pose.copy()
        _, _, _, _, infos = env.step(acts)
        assert_free(sim)
        assert_no_crossing(sim, before, np.flatnonzero(~infos["done"]))
    return "ran"


# ---------------------------------------------------------------------------- actions

_FLOATS = (np.float64, np.float32, np.float16)
_INTS = (np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64)


def _float_array(dtype: Any, finite: bool, shape: Any = 2) -> st.SearchStrategy[np.ndarray]:
    width = np.dtype(dtype).itemsize * 8
    return hnp.arrays(
        dtype,
        shape,
        elements=st.floats(width=width, allow_nan=not finite, allow_infinity=not finite),
    )


def _good_actions() -> st.SearchStrategy[Any]:
    """One agent's action a correct env takes (clipped to [-1, 1] when beyond)."""
    finite = st.floats(allow_nan=False, allow_infinity=False)
    return st.one_of(
        st.sampled_from(_FLOATS).flatmap(lambda d: _float_array(d, True)),
        st.sampled_from(_INTS).flatmap(lambda d: hnp.arrays(d, 2)),
        hnp.arrays(np.bool_, 2),
        st.lists(st.one_of(finite, st.integers(-(2**63), 2**63)), min_size=2, max_size=2),
        st.tuples(finite, finite),
        st.tuples(finite, finite).map(lambda t: np.ma.masked_array(t, mask=False)),
        st.tuples(st.floats(width=32, allow_nan=False, allow_infinity=False), finite).map(
            lambda t: [np.float32(t[0]), np.array(t[1])]
        ),
    )


class _Opaque:
    """An object that is not a number."""

    def __repr__(self) -> str:
        return "<opaque>"


def _bad_actions() -> st.SearchStrategy[Any]:
    """One agent's action a correct env rejects (TypeError/ValueError naming the agent)."""
    finite = st.floats(allow_nan=False, allow_infinity=False)
    return st.one_of(
        # NaN or inf in one entry
        st.sampled_from(_FLOATS).flatmap(
            lambda d: st.tuples(
                _float_array(d, True), st.integers(0, 1), st.sampled_from([np.nan, np.inf, -np.inf])
            ).map(lambda t: _with(t[0], t[1], t[2]))
        ),
        # complex, even with a zero imaginary part
        hnp.arrays(np.complex128, 2),
        st.tuples(finite, finite).map(lambda t: [complex(t[0], 0.0), t[1]]),
        # another shape
        st.sampled_from([(), (1,), (3,), (0,), (1, 2), (2, 1), (2, 2)]).flatmap(
            lambda s: hnp.arrays(np.float64, s, elements=finite)
        ),
        finite,
        # masked entries
        st.tuples(finite, finite, st.integers(0, 1)).map(
            lambda t: np.ma.masked_array(t[:2], mask=[t[2] == 0, t[2] == 1])
        ),
        st.sampled_from(
            [
                None,
                "0.5 0.5",
                b"ab",
                {"v": 0.5, "omega": 0.1},
                {0.5, 0.1},
                frozenset({1.0}),
                _Opaque(),
                [0.5, None],
                [[0.5, 0.1], 0.3],
                ["0.5", "0.1"],
                [0.5, 10**400],
                np.array([0.5, 0.1], dtype=object),
                np.array(["0.5", "0.1"]),
                np.array([1, 2], dtype="datetime64[s]"),
                np.array([1, 2], dtype="timedelta64[s]"),
                [],
            ]
        ),
    )


def _with(arr: np.ndarray, i: int, value: float) -> np.ndarray:
    out = arr.copy()
    out[i] = value
    return out


@dataclass(frozen=True)
class ActionCase:
    """An actions argument, and whom a correct env's error must name (empty: accept it)."""

    actions: Any
    culprits: frozenset[str]
    config: int  # index into ACTION_CONFIGS
    seed: int


#: Env configs of the action and reset properties (cheap resets, walls and circles).
ACTION_CONFIGS: tuple[dict[str, Any], ...] = (
    {"n_followers": 3, "max_cycles": 50},
    {
        "scenario": "corridor",
        "formation": "column",
        "n_followers": 2,
        "leader": "agent",
        "max_cycles": 50,
    },
    {
        "scenario": "obstacles",
        "leader": "random",
        "n_followers": 2,
        "leader_info": "communicated",
        "comm": CommConfig(delay=3, dropout=0.2),
        "max_cycles": 50,
        "dt": 0.5,
    },
)


@st.composite
def action_cases(draw: st.DrawFn) -> ActionCase:
    """The actions of one step: all valid, some agents' entries bad, or the dict wrong."""
    config = draw(st.integers(0, len(ACTION_CONFIGS) - 1))
    agents = _agents(config)
    kind = draw(st.sampled_from(["valid", "valid", "entries", "dict"]))
    acts: dict[Any, Any] = {a: draw(_good_actions()) for a in agents}
    culprits: set[str] = set()
    if kind == "entries":
        bad = draw(st.sets(st.sampled_from(agents), min_size=1))
        for a in bad:
            acts[a] = draw(_bad_actions())
        culprits = {repr(a) for a in bad}
    elif kind == "dict":
        how = draw(st.sampled_from(["not a dict", "missing", "unknown"]))
        if how == "not a dict":
            actions = draw(
                st.sampled_from(
                    [
                        None,
                        list(acts.values()),
                        np.zeros((len(agents), 2)),
                        tuple(acts.items()),
                        "x",
                    ]
                )
            )
            return ActionCase(actions, frozenset({"actions"}), config, draw(st.integers(0, 99)))
        if how == "missing":
            gone = draw(st.sets(st.sampled_from(agents), min_size=1))
            acts = {a: v for a, v in acts.items() if a not in gone}
            culprits = {repr(a) for a in gone}
        else:
            key = draw(
                st.sampled_from(["follower_99", "leader_1", 0, None, b"follower_0", "agent"])
            )
            acts[key] = np.zeros(2)
            culprits = {repr(key)}
    container = draw(st.sampled_from([dict, types.MappingProxyType]))
    return ActionCase(container(acts), frozenset(culprits), config, draw(st.integers(0, 99)))


def _agents(config: int) -> list[str]:
    return list(_env(config).possible_agents)


_ENVS: dict[int, Any] = {}


def _env(config: int) -> Any:
    """One env per action config, built once (a case resets it with its own seed)."""
    if config not in _ENVS:
        _ENVS[config] = formation_env.parallel_env(**ACTION_CONFIGS[config])
    return _ENVS[config]


def run_actions(case: ActionCase) -> str:
    """Reset the case's env, step once, then step with the case's actions.

    A rejected step must name a culprit and leave the env bit-equal to before (and
    steppable); an accepted one must give a valid world.
    """
    env = _env(case.config)
    env.reset(seed=case.seed)
    rng = np.random.default_rng(case.seed)
    env.step(dict(zip(env.agents, _drive(rng, (len(env.agents), 2), True))))
    before, pose = snapshot(env), env.sim.pose.copy()
    try:
        obs, rewards, _, _, infos = env.step(case.actions)
    except (ValueError, TypeError) as err:
        assert case.culprits, f"valid actions rejected: {type(err).__name__}: {err}"
        assert_clear(err, case.culprits)
        assert snapshot(env) == before, "a rejected step changed the env"
        env.step({a: np.zeros(2) for a in env.agents})  # and it still steps
        return "error"
    assert not case.culprits, f"actions naming {sorted(case.culprits)} were accepted"
    assert_parallel_output(env, obs, infos, rewards)
    assert_free(env.sim)
    assert_no_crossing(env.sim, pose, np.arange(1))
    return "ran"


# ---------------------------------------------------------------------------- resets

MAX_SEED = 2**128


@dataclass(frozen=True)
class ResetCase:
    """A seed and options for a parallel env or a vector env of ``num_envs`` worlds."""

    seed: Any
    options: Any
    num_envs: int  # 0: the parallel env
    config: int

    @property
    def valid(self) -> bool:
        s = self.seed
        if s is None:
            return True
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)):
            return False
        return 0 <= int(s) and int(s) + max(self.num_envs, 1) - 1 < MAX_SEED


_INT_TYPES = (np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64)


def _np_ints() -> st.SearchStrategy[Any]:
    def of(t: Any) -> st.SearchStrategy[Any]:
        info = np.iinfo(t)
        return st.integers(int(info.min), int(info.max)).map(t)

    return st.one_of(*(of(t) for t in _INT_TYPES))


def seeds() -> st.SearchStrategy[Any]:
    """Seeds of every type and size: valid, negative, beyond 128 bits, not ints."""
    return st.one_of(
        st.none(),
        st.integers(0, 2**32),
        st.integers(-(2**130), 2**130),
        st.sampled_from([0, MAX_SEED - 1, MAX_SEED - 2, MAX_SEED, -1, 2**64 - 1, 2**64]),
        _np_ints(),
        st.sampled_from([np.uint64(2**64 - 1), np.int64(-1), np.int64(2**63 - 1)]),
        st.floats(),
        st.sampled_from(
            [True, False, np.bool_(True), "1", b"1", [1], (1,), np.array(1), np.array([1])]
        ),
        st.sampled_from([1.0, np.float64(2.0), np.float32(3.0), Fraction(4), 1 + 0j, {}]),
    )


@st.composite
def reset_cases(draw: st.DrawFn) -> ResetCase:
    options = draw(st.sampled_from([None, {}, {"options": 1}, {"seed": 3}]))
    return ResetCase(
        seed=draw(seeds()),
        options=options,
        num_envs=draw(st.sampled_from([0, 0, 1, 3])),
        config=draw(st.integers(0, len(ACTION_CONFIGS) - 1)),
    )


_VENVS: dict[tuple[int, int], Any] = {}


def run_reset(case: ResetCase) -> str:
    """Reset with the case's seed: a clear error naming ``seed`` and no change, or a
    valid start that another reset with the same seed repeats bit for bit."""
    if case.num_envs:
        key = (case.config, case.num_envs)
        if key not in _VENVS:
            _VENVS[key] = formation_env.vector_env(case.num_envs, **ACTION_CONFIGS[case.config])
        env = _VENVS[key]
        env.reset(seed=7)
    else:
        env = _env(case.config)
        env.reset(seed=7)
        env.step({a: np.full(2, 0.5) for a in env.agents})
    before = snapshot(env)
    kwargs = {} if case.num_envs else {"options": case.options}
    try:
        obs, infos = env.reset(seed=case.seed, **kwargs)
    except (ValueError, TypeError) as err:
        assert not case.valid, f"valid seed {case.seed!r} rejected: {err}"
        assert_clear(err, {"seed"})
        assert snapshot(env) == before, "a rejected reset changed the env"
        return "error"
    assert case.valid, f"seed {case.seed!r} of type {type(case.seed).__name__} was accepted"
    if case.num_envs:
        space = env.single_observation_space
        assert all(space.contains(row) for row in obs.reshape(-1, obs.shape[-1]))
        assert np.isfinite(obs).all()
    else:
        assert_parallel_output(env, obs, infos)
    assert_free(env.sim)
    if case.seed is not None:
        again = env.reset(seed=case.seed)[0]
        if case.num_envs:
            np.testing.assert_array_equal(again, obs)
        else:
            for a in obs:
                np.testing.assert_array_equal(again[a], obs[a])
    return "ran"


# ---------------------------------------------------------------------------- filters

NOISE_FIELDS = ("accel_std", "alpha_std", "range_std", "bearing_std", "orientation_std")


@dataclass(frozen=True)
class FilterCase:
    """A filter to build, a belief to start and a few predicts and updates."""

    name: str
    backend: str
    dt: Any
    noise: Any
    params: dict[str, Any]
    mean: Any
    cov: Any
    steps: tuple[tuple[Any, Any, Any], ...]  # (z, follower_pose, mask); z "predict": predict


def _spd(rng: np.random.Generator, scale: float, batch: tuple[int, ...]) -> np.ndarray:
    a = rng.standard_normal((*batch, 5, 5))
    return scale * (a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(5))


#: What a filter case breaks ("": nothing), one input at most.
FILTER_BREAKS = ("", "", "", "name", "backend", "dt", "noise", "params", "mean", "cov", "z")
FILTER_BREAKS += ("follower_pose", "mask")


@st.composite
def filter_cases(draw: st.DrawFn) -> FilterCase:
    """A filter and a run of it: valid throughout, or with one input broken."""
    broken = draw(st.sampled_from(FILTER_BREAKS))
    name = draw(st.sampled_from(estimators.FILTERS)) if broken != "name" else "bogus"
    backend = "numpy"
    if name in ("ekf", "ukf") and draw(st.booleans()):
        backend = "filterpy"
    if broken == "backend":
        backend = draw(st.sampled_from(["cuda", "", None, 1]))
    batch: tuple[int, ...] = () if backend == "filterpy" else draw(st.sampled_from([(), (3,)]))
    long_steps = st.sampled_from([0.5, 5.0, 10.0])
    dt = draw(junk() if broken == "dt" else st.one_of(reals(1e-3, 20.0), long_steps))
    noise_value = st.one_of(reals(1e-4, 10.0), junk()) if broken == "noise" else reals(1e-4, 10.0)
    noise = draw(
        st.one_of(
            st.sampled_from(["tuned", "thesis"] + (["loud", None] if broken == "noise" else [])),
            st.fixed_dictionaries({}, optional=dict.fromkeys(NOISE_FIELDS, noise_value)).map(
                lambda kw: Sub(LeaderNoise, kw)
            ),
        )
    )
    params: dict[str, Any] = {}
    if name == "sppf":
        params["n_particles"] = draw(st.sampled_from([8, 20] + ([1, "10"] if broken else [])))
    if broken == "params":
        params[draw(st.sampled_from(["alpha_", "kernel_", "posterior_"]))] = 1.0
    rng = np.random.default_rng(draw(st.integers(0, 2**32)))
    mean: Any = np.concatenate(
        [rng.uniform(-1, 1, (*batch, 2)), rng.uniform(-20, 20, (*batch, 2)),
         rng.uniform(-4, 4, (*batch, 1))],
        axis=-1,
    )  # fmt: skip
    mean0 = mean.copy()
    kind = draw(st.sampled_from(["nan", "shape", "list"] if broken == "mean" else ["ok", "list"]))
    if kind == "nan":
        mean = _with(mean.reshape(-1), 0, np.nan).reshape(mean.shape)
    elif kind == "shape":
        mean = mean[..., :4]
    elif kind == "list":
        mean = mean.tolist()
    scale = 10.0 ** draw(st.integers(-6, 6))
    kinds = (
        ["asym", "indefinite", "nan", "shape"] if broken == "cov" else ["spd", "diag", "batched"]
    )
    kind = draw(st.sampled_from(kinds))
    cov: Any = _spd(rng, scale, ())
    if kind == "diag":
        cov = np.diag(scale * rng.uniform(1e-3, 10.0, 5))
    elif kind == "asym":
        cov = cov + np.triu(np.full((5, 5), 0.5 * scale), 1)
    elif kind == "indefinite":
        cov = cov - 20.0 * scale * np.linalg.eigvalsh(cov).max() / scale * np.eye(5)
    elif kind == "nan":
        cov = cov.copy()
        cov[0, 0] = np.nan
    elif kind == "shape":
        cov = cov[:4, :4]
    elif kind == "batched":
        cov = _spd(rng, scale, batch)
    steps = []
    n_steps = draw(st.integers(1, 40))
    truth = mean0
    bad_step = draw(st.integers(0, n_steps - 1))
    for k in range(n_steps):
        if draw(st.booleans()) and not (broken in ("z", "follower_pose", "mask") and k == bad_step):
            steps.append(("predict", None, None))
            if isinstance(dt, float) and 0.0 < dt <= 20.0:
                truth = process_model(truth, dt)  # the leader moves as the model says
            continue
        pose: Any = rng.uniform(-10, 10, 3)
        zk = draw(st.sampled_from(["seen", "seen", "seen", "random", "far"]))
        z: Any
        if zk == "seen":  # the leader, moving from where the belief started, measured
            z = measurement_model(truth, pose) + rng.normal(0.0, [0.1, 0.05, 0.05], (*batch, 3))
        elif zk == "random":  # a measurement that fits no trajectory
            z = rng.uniform([0.0, -4.0, -4.0], [10.0, 4.0, 4.0], (*batch, 3))
        else:  # far beyond any prediction: up to 1e300 m
            far = [10.0 ** draw(reals(0.0, 300.0)), draw(reals(-1e3, 1e3)), draw(reals(-1e3, 1e3))]
            z = np.broadcast_to(far, (*batch, 3)).copy()
        mask: Any = None
        if batch and draw(st.booleans()):
            mask = draw(
                st.sampled_from([np.array([True, False, True]), np.array([False] * 3), True])
            )
        if draw(st.integers(0, 4)) == 0:
            z = None
        if k == bad_step and broken == "z":
            zk = draw(st.sampled_from(["nan", "inf", "shape"]))
            z = z if z is not None else np.full((*batch, 3), 1.0)
            if zk == "shape":
                z = z[..., :2]
            else:
                z = _with(z.reshape(-1), 0, np.nan if zk == "nan" else np.inf).reshape(z.shape)
            mask = None
        elif k == bad_step and broken == "follower_pose":
            pose = draw(st.sampled_from([np.array([np.nan, 0.0, 0.0]), pose[:2], None]))
            z = z if z is not None else np.full((*batch, 3), 1.0)
            mask = None
        elif k == bad_step and broken == "mask":
            mask = draw(st.sampled_from([[1, 0], np.ones((2, 3), bool)]))
            z = z if z is not None else np.full((*batch, 3), 1.0)
        steps.append((z, pose, mask))
    return FilterCase(name, backend, dt, noise, params, mean, cov, tuple(steps))


def assert_belief(b: Any, who: str) -> None:
    """A finite mean and a finite, symmetric, positive definite covariance."""
    mean, cov = np.asarray(b.mean), np.asarray(b.cov)
    assert np.isfinite(mean).all(), f"{who}: mean {mean}"
    assert np.isfinite(cov).all(), f"{who}: cov {cov}"
    chol = getattr(b, "chol", None)
    if chol is not None:  # a square-root filter: its factor is the belief's covariance
        assert np.isfinite(chol).all(), f"{who}: chol {chol}"
        diag = np.diagonal(chol, axis1=-2, axis2=-1)
        assert (diag > 0).all() and np.array_equal(chol, np.tril(chol)), f"{who}: chol {chol}"
        return
    asym = np.abs(cov - np.swapaxes(cov, -1, -2)).max()
    assert asym <= 1e-9 * max(np.abs(cov).max(), 1e-300), f"{who}: asymmetric cov ({asym:.3g})"
    try:
        np.linalg.cholesky(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    except np.linalg.LinAlgError:
        raise AssertionError(
            f"{who}: cov not positive definite (eigenvalues {np.linalg.eigvalsh(cov).min():.3g})"
        ) from None


def run_filter(case: FilterCase) -> str:
    """Build the filter, start the belief, predict and update: each call either raises
    a clear error naming its argument or returns a valid belief."""
    noise: Any = case.noise
    try:
        if isinstance(noise, Sub):
            noise = noise.build()
        f = estimators.make_filter(
            case.name, case.dt, noise=noise, backend=case.backend, **case.params
        )
    except (ValueError, TypeError) as err:
        names = {"name", "dt", "noise", "backend", *case.params}
        assert_clear(err, names | (noise.names() if isinstance(noise, Sub) else set()))
        return "error"
    try:
        b = f.initial_belief(case.mean, case.cov)
    except (ValueError, TypeError) as err:
        assert_clear(err, {"mean", "cov"})
        return "error"
    assert_belief(b, "initial belief")
    outcome = "ran"
    for k, (z, pose, mask) in enumerate(case.steps):
        try:
            if isinstance(z, str):
                b = f.predict(b)
            else:
                b = f.update(b, z, pose, mask)
        except (ValueError, TypeError) as err:
            assert_clear(err, {"z", "follower_pose", "mask"})
            outcome = "error"
            continue  # beliefs are immutable: go on from the last one
        assert_belief(b, f"step {k} ({'predict' if isinstance(z, str) else 'update'})")
    return outcome


# ---------------------------------------------------------------------------- registry

#: Each property: its strategy and its check.
PROPERTIES: dict[str, tuple[Callable[..., st.SearchStrategy[Any]], Callable[[Any], str]]] = {
    "configs": (config_cases, run_config),
    "walls": (wall_cases, run_walls),
    "actions": (action_cases, run_actions),
    "resets": (reset_cases, run_reset),
    "filters": (filter_cases, run_filter),
}
