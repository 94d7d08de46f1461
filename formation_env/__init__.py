"""formation-env: leader-follower formation control of Pioneer 3-AT robots.

>>> import formation_env
>>> env = formation_env.parallel_env()      # PettingZoo ParallelEnv
>>> obs, infos = env.reset(seed=0)

``env()`` is the AEC form, ``vector_env(num_envs=B)`` steps B worlds in one call.
Configuration: :class:`FormationConfig` (keyword overrides are accepted by every factory).
"""

from __future__ import annotations

from formation_env.config import (
    CommConfig,
    FormationConfig,
    MotionNoise,
    RewardConfig,
    RobotConfig,
    SensorNoise,
    SonarConfig,
)
from formation_env.env import FormationEnv
from formation_env.formation_v0 import env, parallel_env, raw_env, vector_env
from formation_env.vector import FormationVectorEnv

__version__ = "0.1.0"

__all__ = [
    "CommConfig",
    "FormationConfig",
    "FormationEnv",
    "FormationVectorEnv",
    "MotionNoise",
    "RewardConfig",
    "RobotConfig",
    "SensorNoise",
    "SonarConfig",
    "env",
    "parallel_env",
    "raw_env",
    "vector_env",
]


def _register() -> None:
    """Register ``formation_v0`` where the installed PettingZoo has a registry."""
    try:
        from pettingzoo.utils import registration  # type: ignore[attr-defined]
    except ImportError:  # PettingZoo releases without a registry
        return
    register = getattr(registration, "register", None)
    if callable(register):
        register(id="formation_v0", entry_point="formation_env.formation_v0:parallel_env")


_register()
