"""RLlib: the formation env as an RLlib multi-agent env, and a shared-policy PPO config.

The env is the PettingZoo ``parallel_env`` through RLlib's ``ParallelPettingZooEnv``
(``pip install "formation-env[distributed]"``, i.e. ``ray[rllib]``). Two behaviours of
that wrapper (Ray 2.61) matter here:

* it writes ``"__all__"`` into the terminations/truncations dicts the env returned.
  :class:`~formation_env.env.FormationEnv` returns fresh dicts every step, so this
  mutation never leaks into the env's state;
* its ``render()`` calls ``par_env.render(self.render_mode)`` with an argument, while a
  PettingZoo env's ``render()`` takes none. :class:`FormationRLlibEnv` overrides it.

``examples/train_rllib.py`` is the command line around :func:`ppo_config`.
"""

from __future__ import annotations

from typing import Any

from formation_env.integrations import missing_library

try:
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise missing_library(__name__, "ray[rllib]", "distributed") from exc

import formation_env

__all__ = ["SHARED_POLICY", "FormationRLlibEnv", "ppo_config"]

#: The one policy every follower shares in :func:`ppo_config`.
SHARED_POLICY = "shared_follower"


class FormationRLlibEnv(ParallelPettingZooEnv):
    """RLlib's ``ParallelPettingZooEnv`` around :class:`formation_env.FormationEnv`.

    Args:
        env_config: FormationConfig fields and ``render_mode`` (RLlib passes its
            ``env_config`` dict here); an unknown key raises ``ValueError`` naming it.
    """

    def __init__(self, env_config: dict[str, Any] | None = None) -> None:
        cfg = dict(env_config or {})
        render_mode = cfg.pop("render_mode", None)
        self.render_mode = render_mode
        super().__init__(formation_env.parallel_env(render_mode=render_mode, **cfg))

    def render(self) -> Any:
        """Render without the mode argument RLlib's wrapper would pass."""
        return self.par_env.render()


def ppo_config(
    env_config: dict[str, Any],
    *,
    env_runners: int = 0,
    batch_size: int = 4000,
    epochs: int = 5,
    seed: int = 0,
    hidden: tuple[int, ...] = (64, 64),
) -> Any:
    """RLlib's ``PPOConfig`` with one policy shared by every follower.

    Args:
        env_config: FormationConfig fields for :class:`FormationRLlibEnv`.
        env_runners: Remote env runners (0: sample in the driver).
        batch_size: Train batch per learner [env steps].
        epochs: SGD epochs per batch.
        seed: RLlib's seed.
        hidden: Hidden layer widths of the shared MLP.

    Returns:
        The config; ``.build_algo()`` makes the PPO algorithm.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return (
        PPOConfig()
        .environment(FormationRLlibEnv, env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=env_runners, rollout_fragment_length="auto")
        .training(
            train_batch_size_per_learner=batch_size,
            minibatch_size=min(batch_size, 512),
            num_epochs=epochs,
            lr=3e-4,
            gamma=0.98,
        )
        .multi_agent(
            policies={SHARED_POLICY},
            policy_mapping_fn=lambda agent_id, episode, **kw: SHARED_POLICY,
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    SHARED_POLICY: RLModuleSpec(
                        model_config=DefaultModelConfig(fcnet_hiddens=list(hidden))
                    )
                }
            )
        )
        .debugging(seed=seed)
    )
