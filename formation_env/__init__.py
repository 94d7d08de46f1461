"""formation-env: leader-follower formation control of Pioneer 3-AT robots.

>>> import formation_env
>>> env = formation_env.parallel_env()      # PettingZoo ParallelEnv
>>> obs, infos = env.reset(seed=0)

``env()`` is the AEC form, ``vector_env(num_envs=B)`` steps B worlds in one call.
Configuration: :class:`FormationConfig` (keyword overrides are accepted by every factory).
Importing the package registers ``formation_env/formation-v1`` with PettingZoo
(``pettingzoo.make("parallel", ...)``) and ``formation_env/Follower-v1``, the one-robot
:class:`~formation_env.single.SingleAgentEnv`, with Gymnasium.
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
from formation_env.formation_v1 import env, parallel_env, raw_env, vector_env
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


#: PettingZoo registry ids, one line per env version: id -> (parallel, AEC) entry points.
#: v0 is retired: its entry points raise ``DeprecatedEnv`` saying what changed in v1.
PETTINGZOO_ENVS: dict[str, tuple[str, str]] = {
    "formation_env/formation-v1": (
        "formation_env.formation_v1:parallel_env",
        "formation_env.formation_v1:env",
    ),
    "formation_env/formation-v0": (
        "formation_env.formation_v0:parallel_env",
        "formation_env.formation_v0:env",
    ),
}
#: Gymnasium registry ids of the one-robot view, one line per env version (v0 is
#: retired with formation_v0: Gymnasium's ``make`` names v1 for it).
GYMNASIUM_ENVS: dict[str, str] = {
    "formation_env/Follower-v1": "formation_env.single:SingleAgentEnv",
}
#: The current PettingZoo id (``pettingzoo.make("parallel", REGISTRY_ID)``).
REGISTRY_ID = "formation_env/formation-v1"


def _register() -> None:
    """Register the envs with Gymnasium's registry and, where it has one, PettingZoo's.

    Neither registry loads plugins: Gymnasium 1.0 removed its ``gymnasium.envs``
    entry-point group and PettingZoo 1.28's registry reads none, so the ids exist once
    ``formation_env`` is imported. ``gymnasium.make("formation_env:formation_env/Follower-v1")``
    imports it first (Gymnasium's ``module:id`` form); PettingZoo has no such form.
    """
    import gymnasium
    import pettingzoo

    for gym_id, entry_point in GYMNASIUM_ENVS.items():
        if gym_id not in gymnasium.registry:
            gymnasium.register(gym_id, entry_point=entry_point)
    register = getattr(pettingzoo, "register", None)
    if register is None:  # PettingZoo < 1.28 has no registry
        return
    for pz_id, (parallel, aec) in PETTINGZOO_ENVS.items():
        for kind, registry, entry_point in (
            ("parallel", pettingzoo.parallel_registry, parallel),
            ("aec", pettingzoo.aec_registry, aec),
        ):
            if pz_id not in registry:
                register(kind, pz_id, entry_point=entry_point)


_register()
