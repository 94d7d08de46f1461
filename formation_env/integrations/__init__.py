"""Adapters from the env to learning libraries: the one layer of ``formation_env`` that
imports anything above it.

The rest of ``formation_env`` (the simulator and the env) imports nothing from
``controllers``, ``estimators``, ``baselines`` or an RL library
(``tests/test_layers.py`` checks it). The modules here may, each importing its library
when it is imported itself (this package's ``__init__`` imports none of them):

=========================================  ==============================================
module                                     what
=========================================  ==============================================
:mod:`formation_env.integrations.features`  observation transforms for learned policies
                                           (the ``"tracking"`` features use the thesis's
                                           feed-forward of :mod:`controllers`), field
                                           selection and fixed normalisation; no RL
                                           library, so every adapter shares them
:mod:`formation_env.integrations.sb3`       a native Stable-Baselines3 ``VecEnv`` over
                                           ``vector_env``, ``SB3Policy``, model metadata
:mod:`formation_env.integrations.supersuit` SuperSuit's ``concat_vec_envs_v1`` path to SB3,
                                           made correct
:mod:`formation_env.integrations.rllib`     RLlib's ``ParallelPettingZooEnv`` around the env,
                                           a shared-policy PPO config
:mod:`formation_env.integrations.torchrl`   a batched TorchRL env over ``vector_env`` (group
                                           ``"followers"``, the global ``state``),
                                           ``TorchRLPolicy``, actor checkpoints
=========================================  ==============================================

TorchRL's own ``torchrl.envs.PettingZooWrapper(env=formation_env.parallel_env())`` also
wraps the env as it is (every agent shares one space and no agent leaves mid-episode;
``tests/formation_env/integrations/test_torchrl.py`` runs it), one world per wrapper;
:mod:`formation_env.integrations.torchrl` steps B worlds in one call.
"""

from __future__ import annotations

__all__ = ["missing_library"]


def missing_library(module: str, needs: str, extra: str) -> ImportError:
    """The error of an integration ``module`` imported without its library ``needs``,
    with the install command of the project's ``extra``."""
    return ImportError(
        f"{module} needs {needs}: pip install torch==2.13.0 && pip install "
        f"'formation-env[{extra}]' (torch first: the CPU build)"
    )
