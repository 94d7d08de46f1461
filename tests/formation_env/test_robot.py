"""The robot module: the one home of the P3AT's limits and sonar ring."""

import numpy as np
import pytest

import formation_env
from formation_env import config, kernels
from formation_env.robot import P3AT, P3AT_SONARS, P3AT_SONARS_MM_DEG, RobotConfig


def test_sonar_ring_in_si_units_and_the_simulator_casts_from_it():
    assert P3AT_SONARS.shape == (16, 3)
    np.testing.assert_allclose(P3AT_SONARS[:, :2] * 1000.0, P3AT_SONARS_MM_DEG[:, :2])
    np.testing.assert_allclose(np.degrees(P3AT_SONARS[:, 2]), P3AT_SONARS_MM_DEG[:, 2])
    assert np.sum(P3AT_SONARS[:, 0] > 0) == 8  # 8 front and 8 rear sonars (Sec. 3.1.1)
    env = formation_env.parallel_env(n_followers=1)
    ray_xy, ray_angle = kernels.sonar_rays(P3AT_SONARS, env.config.sonar.cone_width,
                                           env.config.sonar.rays_per_cone)
    np.testing.assert_array_equal(env.sim.ray_xy, ray_xy)
    np.testing.assert_array_equal(env.sim.ray_angle, ray_angle)


def test_one_robot_config_serves_the_env_and_the_controllers():
    from controllers import expert_policy
    from controllers.dynamic_fl import DynamicFLGains

    assert config.RobotConfig is RobotConfig and formation_env.RobotConfig is RobotConfig
    assert (P3AT.v_max, P3AT.w_max, P3AT.a_max, P3AT.alpha_max) == (0.6, 0.75, 0.3, 0.8)
    assert DynamicFLGains().limits is P3AT
    slow = RobotConfig(v_max=0.3, w_max=0.5)
    env = formation_env.parallel_env(n_followers=1, robot=slow)
    assert expert_policy("dynamic_fl", env).limits is slow
    assert expert_policy("dynamic_fl", env).controller.gains.limits is slow


def test_bad_robot_fields_raise_naming_them():
    with pytest.raises(ValueError, match=r"RobotConfig.alpha_max must be a finite number > 0, got -1"):
        RobotConfig(alpha_max=-1)
    with pytest.raises(TypeError, match="length"):
        RobotConfig(length=0.5)  # the body's drawing size was never read: gone
