"""Config validation: flags, magnitudes, -0.0, slot angles, finite rewards."""

import math
import re

import numpy as np
import pytest

import formation_env
from formation_env import (
    CommConfig,
    FormationConfig,
    MotionNoise,
    RewardConfig,
    RobotConfig,
    SensorNoise,
    SonarConfig,
)
from formation_env.config import MAX_VALUE
from formation_env.formations import TABLE3_1, formation_slots


@pytest.mark.parametrize("name", ["terminate_on_collision", "motion_noise", "sensor_noise"])
@pytest.mark.parametrize("value", ["False", "yes", 1, 0, 1.0, None, [True]])
def test_flags_take_only_bools(name, value):
    with pytest.raises(
        ValueError, match=rf"FormationConfig.{name} must be a bool.*got {re.escape(repr(value))}"
    ):
        FormationConfig(**{name: value})


def test_numpy_bools_are_read_as_bools():
    cfg = FormationConfig(terminate_on_collision=np.True_, motion_noise=np.False_)
    assert cfg.terminate_on_collision is True and cfg.motion_noise is False
    assert cfg.motion.v_std == 0.0


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: MotionNoise(v_std=1e300), r"MotionNoise.v_std must be <= 100000, got 1e\+300"),
        (lambda: SensorNoise(range_std=1e300), r"SensorNoise.range_std must be <= 100000"),
        (lambda: CommConfig(pos_std=1e300), r"CommConfig.pos_std must be <= 100000"),
        (lambda: SonarConfig(max_range=1e39), r"SonarConfig.max_range must be <= 100000"),
        (lambda: RobotConfig(radius=1e39), r"RobotConfig.radius must be <= 100000"),
        (lambda: RewardConfig(w_d=1e300), r"RewardConfig.w_d must be <= 100000"),
        (lambda: FormationConfig(formation=[(1e39, math.pi)]), r"slots need d <= 100000 \[m\]"),
        (lambda: FormationConfig(dt=2**63), r"FormationConfig.dt must be <= 100000, got 922337"),
        (lambda: FormationConfig(dt=10**400), r"FormationConfig.dt must be a finite number > 0"),
        (lambda: FormationConfig(spacing=1e300), r"FormationConfig.spacing must be <= 100000"),
        (lambda: FormationConfig(max_cycles=2**63), r"max_cycles must be <= 4611686018427387904"),
        (lambda: FormationConfig(warmup_steps=True), r"warmup_steps must be an int >= 0, got True"),
        (lambda: FormationConfig(warmup_steps=10**30), r"warmup_steps must be <= "),
        (lambda: CommConfig(dropout=True), r"CommConfig.dropout must be in \[0, 1\), got True"),
        (lambda: SonarConfig(rays_per_cone=True), r"rays_per_cone must be an int >= 1, got True"),
        (lambda: SonarConfig(rays_per_cone=10**6), r"rays_per_cone must be <= 1000"),
        (lambda: SonarConfig(cone_width=7.0), r"SonarConfig.cone_width must be <= 2π .*got 7.0"),
        (lambda: FormationConfig(n_followers=10**6), r"n_followers must be <= 1000"),
        (lambda: FormationConfig(formation=[(1.0, 0.0)] * 1001), r"at most 1000 slots, got 1001"),
        (lambda: FormationConfig(formation=[(10**400, 0.0)]), r"formation must be a shape name"),
        (lambda: FormationConfig(spawn_max_tries=10**9), r"spawn_max_tries must be <= 10000"),
    ],
)
def test_values_the_simulator_cannot_represent_are_rejected(factory, match):
    with pytest.raises(ValueError, match=match):
        factory()


def test_the_largest_accepted_values_run_to_finite_observations_and_rewards():
    big = RewardConfig(**{name: MAX_VALUE for name in RewardConfig.__dataclass_fields__})
    env = formation_env.parallel_env(
        formation=[(MAX_VALUE, math.pi)],  # the follower is 100 km from its slot's leader
        reward=big,
        sensor_noise=SensorNoise(**{n: MAX_VALUE for n in SensorNoise.__dataclass_fields__}),
        comm=CommConfig(pos_std=MAX_VALUE, v_std=MAX_VALUE),
        leader_info="communicated",
        sonar=SonarConfig(max_range=MAX_VALUE),
        spawn_xy_std=MAX_VALUE,
    )
    env.reset(seed=0)
    for _ in range(20):
        obs, rew, *_ = env.step({a: np.array([1.0, -1.0]) for a in env.agents})
        assert all(np.all(np.isfinite(o)) for o in obs.values())
        assert all(np.isfinite(r) for r in rew.values()) and min(rew.values()) < -1e9


@pytest.mark.parametrize("name", ["spawn_xy_std", "spawn_theta_std"])
def test_a_negative_zero_std_reads_as_zero(name):
    cfg = FormationConfig(**{name: -0.0}, motion_noise=MotionNoise(v_std=-0.0))
    assert math.copysign(1.0, getattr(cfg, name)) == 1.0
    assert math.copysign(1.0, cfg.motion.v_std) == 1.0
    formation_env.parallel_env(cfg).reset(seed=0)  # numpy refuses a scale of -0.0


def test_slot_angles_are_wrapped_into_the_observation_space():
    env = formation_env.parallel_env(formation=[(1.0, 1.5 * math.pi, -1.5 * math.pi)])
    obs, _ = env.reset(seed=0)
    slot = obs["follower_0"][env.obs_layout["slot"]]
    assert slot[1] == pytest.approx(-0.5 * math.pi) and slot[2] == pytest.approx(0.5 * math.pi)
    assert env.observation_space("follower_0").contains(obs["follower_0"])


def test_named_shapes_keep_their_slots_bit_for_bit():
    np.testing.assert_array_equal(FormationConfig(formation="table3_1").slots, TABLE3_1)
    for shape in ("line", "column", "wedge", "diamond", "triangle"):
        np.testing.assert_array_equal(
            FormationConfig(formation=shape, n_followers=6).slots, formation_slots(shape, 6)
        )
