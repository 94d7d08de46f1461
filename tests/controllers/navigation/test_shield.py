"""The DES shield around a learned policy: the shipped PPO follower, trained in the open
world, driven through the office with and without the shield."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from controllers.navigation.follower import ShieldedPolicy, des_expert  # noqa: E402
from formation_env.integrations.sb3 import SB3Policy  # noqa: E402
from formation_env.vector import FormationVectorEnv  # noqa: E402

SHIPPED = Path(__file__).resolve().parents[3] / "examples" / "models" / "ppo_follower.zip"
B = 6


def _office_run(shield: bool) -> tuple[np.ndarray, np.ndarray, int]:
    """Follower collisions per world until its episode ends, goals reached, overrides."""
    env = FormationVectorEnv(
        B,
        scenario="office",
        leader="des",
        formation="wedge",
        n_followers=4,
        leader_info="communicated",
        max_cycles=600,
    )
    obs, _ = env.reset(seed=0)
    ppo = SB3Policy.load(SHIPPED, env)
    policy = ShieldedPolicy(ppo, des_expert(env), enabled=shield)
    live = np.ones(B, bool)
    hits = np.zeros(B, np.int64)
    reached = np.zeros(B, bool)
    for _ in range(600):  # bounded by max_cycles
        obs, _, _, truncated, infos = env.step(policy.act_batch(obs))
        hits[live] = infos["robot_collisions"][live, 1:].sum(-1)  # before an auto-reset
        reached |= live & infos["goal_reached"]  # the leader arrived
        live &= ~(infos["goal_reached"] | truncated[:, 0])
        if not live.any():
            break
    return hits, reached, policy.overrides


def test_shield_keeps_an_open_world_policy_off_the_office_furniture():
    torch.set_num_threads(1)
    bare, _, none = _office_run(shield=False)
    shielded, _, overrides = _office_run(shield=True)
    assert none == 0 and overrides > 0
    assert np.all(bare > 0)  # the learned follower alone hits the office, every world
    assert shielded.sum() * 10 <= bare.sum()
    assert (shielded == 0).sum() >= B - 1
    # (the DES leader paces itself by its team's lag: within 60 s it need not arrive)
