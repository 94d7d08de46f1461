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


#: Id in PettingZoo's registry (``pettingzoo.make("parallel", REGISTRY_ID)``).
REGISTRY_ID = "formation_env/formation-v0"


def _register() -> None:
    """Register the env in PettingZoo's registries where the installed version has them."""
    import pettingzoo

    register = getattr(pettingzoo, "register", None)
    if register is None:  # PettingZoo < 1.28 has no registry
        return
    registries = {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}
    entry = {
        "parallel": "formation_env.formation_v0:parallel_env",
        "aec": "formation_env.formation_v0:env",
    }
    for kind, registry in registries.items():
        if REGISTRY_ID not in registry:
            register(kind, REGISTRY_ID, entry_point=entry[kind])


_register()
