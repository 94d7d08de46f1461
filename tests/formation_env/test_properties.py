"""Property-based tests (hypothesis) over configs, actions, resets and filters.

Each property asserts, for every input drawn, either a clear ``ValueError``/``TypeError``
that names the field, argument or agent at fault, or a valid run: finite observations
inside the observation space, no robot in a wall or an obstacle and none crossing a
wall between two steps, finite and positive definite beliefs; a rejected step or reset
leaves the env bit-equal to before. The strategies and checks live in
``tests/strategies.py`` and are shared with ``benchmarks/fuzz.py``, which draws far
more inputs. Derandomized (the same examples every run); the file runs in about a minute.

The second half holds the regression tests of the defects these properties found.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pettingzoo.test import api_test, parallel_api_test
from strategies import (
    MAX_MESSAGE,
    ConfigCase,
    action_cases,
    assert_belief,
    assert_free,
    build_overrides,
    config_cases,
    filter_cases,
    reset_cases,
    run_actions,
    run_config,
    run_filter,
    run_reset,
    run_walls,
    snapshot,
    wall_cases,
)

import estimators
import formation_env
from estimators.models import LeaderNoise


def budget(n: int) -> settings:
    """``n`` derandomized examples, no deadline (the first call compiles kernels)."""
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@budget(500)
@given(config_cases())
def test_a_config_is_rejected_naming_its_field_or_runs_in_free_space(case):
    assert run_config(case) in ("error", "ran")


@budget(100)
@given(wall_cases())
def test_robots_driven_into_walls_stay_out_of_them_and_cross_none(case):
    assert run_walls(case) in ("error", "ran")


@budget(400)
@given(action_cases())
def test_actions_are_rejected_naming_the_agent_leaving_the_env_as_it_was_or_run(case):
    assert run_actions(case) == ("error" if case.culprits else "ran")


@budget(200)
@given(reset_cases())
def test_a_seed_is_rejected_naming_seed_leaving_the_env_as_it_was_or_starts_a_valid_episode(case):
    assert run_reset(case) == ("ran" if case.valid else "error")


@budget(300)
@given(filter_cases())
def test_filters_reject_inputs_naming_them_or_return_definite_beliefs(case):
    assert run_filter(case) in ("error", "ran")


@budget(20)
@given(config_cases(), st.integers(0, 2**16))
def test_pettingzoo_api_tests_pass_on_drawn_configs(case, seed):
    """PettingZoo's parallel and AEC API tests (the AEC one checks every observation
    against its space and dtype) on configs the validator accepts."""
    try:
        overrides = build_overrides(case)
        formation_env.parallel_env(**overrides).reset(seed=0)
    except (ValueError, TypeError):
        assume(False)  # rejected configs are the property above's
    assume(not any(callable(v) and not isinstance(v, type) for v in overrides.values()))
    par = formation_env.parallel_env(**overrides)
    par.action_space(par.possible_agents[0]).seed(seed)  # one space shared by all agents
    try:
        parallel_api_test(par, num_cycles=3)
        aec = formation_env.env(**overrides)
        aec.action_space(aec.possible_agents[0]).seed(seed)
        api_test(aec, num_cycles=3)
    except ValueError as err:  # an unseeded reset drew a start where the formation does not fit
        assert "could not place follower_" in str(err)


# ---------------------------------------------------------------------------- regressions
# Defects the properties above (or benchmarks/fuzz.py, which runs them on more inputs) found.


def test_a_control_period_below_a_millisecond_is_refused():
    # was: accepted down to 5e-324 s; the approx_linearization expert's feedforward, which
    # differentiates observations over dt, then overflowed to NaN actions (dt = 1e-300)
    with pytest.raises(ValueError, match=r"^FormationConfig.dt must be >= 0.001 \[s\], got 1e-300"):
        formation_env.FormationConfig(dt=1e-300)
    env = formation_env.parallel_env(expert="approx_linearization", dt=1e-3, max_cycles=5)
    _, infos = env.reset(seed=59162)
    for _ in range(4):
        _, _, _, _, infos = env.step({a: np.array([0.5, -0.5]) for a in env.agents})
        assert all(np.isfinite(i["expert_action"]).all() for i in infos.values())


def test_a_leader_ids_that_is_not_a_sequence_is_named():
    # was: TypeError: 'float' object is not iterable
    with pytest.raises(ValueError, match=r"FormationConfig.leader_ids must be 5 ints .* got -inf"):
        formation_env.FormationConfig(leader_ids=-math.inf)


@pytest.mark.parametrize("field", ["scenario", "leader_info"])
def test_an_array_for_a_name_field_is_named(field):
    # was: ValueError: The truth value of an array with more than one element is ambiguous
    with pytest.raises(ValueError, match=rf"FormationConfig.{field} must be one of"):
        formation_env.FormationConfig(**{field: np.array([0.5, 0.5])})


def test_a_long_list_of_bad_slots_gets_a_one_line_message():
    # was: a message of 9070 characters listing every slot
    with pytest.raises(ValueError) as err:
        formation_env.FormationConfig(formation=[(1.5, 0.0)] * 3 + [(-1.0, 0.0)] * 500)
    msg = str(err.value)
    assert len(msg) < 200
    assert "got slot 3 = [-1.0, 0.0, 0.0] (500 bad slots in all)" in msg
    with pytest.raises(ValueError, match=r"got d = 1e\+39 in slot 1 \(2 bad slots in all\)$"):
        formation_env.FormationConfig(formation=[(1.5, 0.0), (1e39, 1.0), (1e39, 2.0)])


def test_a_shape_too_tight_for_its_spacing_names_spacing():
    # was: "overlapping slots" naming only formation, which the user had not set
    with pytest.raises(ValueError, match=r"the 'wedge' shape at spacing=0.3 m is too tight$"):
        formation_env.parallel_env(scenario="office", spacing=0.3)
    with pytest.raises(ValueError, match=r"overlapping slots: robots 1 and 2 .* is needed$"):
        formation_env.FormationConfig(formation=[(1.0, 0.0), (1.1, 0.0)])  # a list: no hint


@pytest.mark.parametrize("num_envs", [0, 2])
def test_a_leader_plugin_that_cannot_start_on_the_map_names_the_leader(num_envs):
    # was: ValueError: VoronoiPlanner needs at least 2 walls or circles ... (no field named)
    env = (
        formation_env.vector_env(num_envs, leader="des")
        if num_envs
        else formation_env.parallel_env(leader="des", n_followers=2)
    )
    before = snapshot(env)
    with pytest.raises(
        ValueError,
        match=r"^FormationConfig.leader 'des' could not start in scenario 'open': VoronoiPlanner",
    ):
        env.reset(seed=0)
    assert snapshot(env) == before


def test_the_filters_dt_check_takes_any_number_and_bounds_it():
    # was: TypeError: ufunc 'isfinite' not supported (an int beyond float range); dt = 1e39
    # gave inf covariances and dt = 1e300 an OverflowError in the predict
    for backend in ("numpy", "filterpy"):
        with pytest.raises(ValueError, match=r"^dt must be a finite float > 0 \[s\], got 1000"):
            estimators.make_filter("ukf", dt=10**400, backend=backend)
        with pytest.raises(ValueError, match=r"^dt must be <= 100000 \[s\], got 1e\+39"):
            estimators.make_filter("ekf", dt=1e39, backend=backend)
    for name in estimators.FILTERS:  # the longest step taken gives a definite belief
        f = estimators.make_filter(name, dt=1e5)
        b = f.initial_belief(np.array([0.3, 0.05, 2.0, 1.0, 0.2]), np.eye(5))
        assert_belief(f.predict(b), name)


def test_leader_noise_stds_are_bounded_and_checked_without_foreign_errors():
    with pytest.raises(ValueError, match=r"^LeaderNoise.range_std must be a finite float > 0"):
        LeaderNoise(range_std=10**400)  # was: TypeError from np.isfinite
    with pytest.raises(ValueError, match=r"^LeaderNoise.accel_std must be <= 100000, got 1e\+300"):
        LeaderNoise(accel_std=1e300)  # was: accepted, then inf covariances
    with pytest.raises(ValueError, match=r"^LeaderNoise.alpha_std must be a finite float > 0"):
        LeaderNoise(alpha_std=True)


@pytest.mark.parametrize("name", ["ukf", "srukf", "sppf", "imm"])
def test_a_mask_of_the_wrong_shape_is_named(name):
    # was: numpy's "operands could not be broadcast together with remapped shapes"
    f = estimators.make_filter(name)
    b = f.initial_belief(np.tile([0.3, 0.05, 2.0, 1.0, 0.2], (3, 1)), np.eye(5))
    z = np.tile([2.0, 0.1, 0.1], (3, 1))
    with pytest.raises(
        ValueError, match=r"^mask must broadcast to the batch shape \(3,\), got shape \(2,\)"
    ):
        f.update(b, z, np.zeros(3), mask=[True, False])
    fp = estimators.make_filter("ukf", backend="filterpy")
    bf = fp.initial_belief(np.array([0.3, 0.05, 2.0, 1.0, 0.2]), np.eye(5))
    with pytest.raises(
        ValueError, match=r"^mask of a filterpy filter \(one belief\) must be one bool"
    ):
        fp.update(bf, z[0], np.zeros(3), mask=np.ones(2, bool))  # was: "truth value ... ambiguous"


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_an_srukf_downdate_that_rounding_breaks_falls_back_to_qr(kernel):
    # was: LinAlgError "cholupdate: the downdate would make the matrix not positive
    # definite" on an ordinary prior (heading std 2.5 rad) and measurement
    a = np.array([[-0.4, 0.2], [1.8, -0.8], [-1.1, -0.6], [1.0, -0.2], [1.3, -1.9]])
    P = a @ a.T + np.eye(5)
    mean, z = np.array([0.3, 0.05, 2.0, 1.0, 0.2]), np.array([0.7, 1.2, -0.3])
    f = estimators.make_filter("srukf", kernel=kernel)
    post = f.update(f.initial_belief(mean, P), z, np.zeros(3))
    assert_belief(post, kernel)
    qr = estimators.make_filter("srukf", kernel=kernel, posterior="qr")
    ref = qr.update(qr.initial_belief(mean, P), z, np.zeros(3))
    np.testing.assert_array_equal(post.chol, ref.chol)
    np.testing.assert_array_equal(post.mean, ref.mean)


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_the_filterpy_backend_returns_symmetric_definite_beliefs(name):
    # was: filterpy's own P, indefinite (eigenvalues down to -60 at dt = 5) or asymmetric
    rng = np.random.default_rng(0)
    f = estimators.make_filter(name, dt=5.0, backend="filterpy")
    for trial in range(20):
        b = f.initial_belief(np.array([0.3, 0.05, 2.0, 1.0, 0.2]), np.eye(5))
        for _ in range(10):
            z = np.array([rng.uniform(0.1, 10.0), rng.uniform(-3, 3), rng.uniform(-3, 3)])
            b = f.update(f.predict(b), z, np.zeros(3))
            np.testing.assert_array_equal(b.cov, b.cov.T)
            assert_belief(b, f"{name} trial {trial}")


@pytest.mark.parametrize("name", estimators.FILTERS)
def test_an_innovation_beyond_1e8_sigma_is_refused_and_one_within_gives_a_definite_belief(name):
    # was: accepted up to 1e154 sigma, leaving a singular factor or covariance (a range
    # of 2.5e16 m in the SRUKF, 6e16 m in the SRCDKF and filterpy's EKF)
    f = estimators.make_filter(name)
    mean = np.array([0.3, 0.05, 2.0, 1.0, 0.2])
    b = f.predict(f.initial_belief(mean, np.eye(5)))
    with pytest.raises(ValueError, match=r"z = \[2\.5e\+16, 0\.1, 0\.1\] is too far"):
        f.update(b, np.array([2.5e16, 0.1, 0.1]), np.zeros(3))
    post = f.update(b, np.array([1e7, 0.1, 0.1]), np.zeros(3))  # ~1e7 sigma: taken
    assert_belief(post, name)
    assert_belief(f.predict(post), name)


def test_the_message_bound_and_the_free_space_check_fail_when_they_should():
    """The checks behind the properties are not vacuous."""
    from strategies import assert_clear

    with pytest.raises(AssertionError, match="names none of"):
        assert_clear(ValueError("something went wrong"), {"dt"})
    with pytest.raises(AssertionError, match="characters"):
        assert_clear(ValueError("dt " + "x" * MAX_MESSAGE), {"dt"})
    with pytest.raises(AssertionError, match="names none of"):
        assert_clear(ValueError("bad width"), {"dt"})  # a word, not a substring
    env = formation_env.parallel_env(scenario="corridor", formation="column", n_followers=1)
    env.reset(seed=0)
    env.sim.pose[0, 1, 1] = 0.1  # follower_0 10 cm from the wall y = 0, radius 0.3
    with pytest.raises(AssertionError, match="inside a wall"):
        assert_free(env.sim)
    case = ConfigCase({"dt": -1.0}, seed=0, steps=1, vector=0, full_speed=True)
    assert run_config(case) == "error"
