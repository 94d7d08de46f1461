"""formation_env.integrations.rllib: the PettingZoo wrapper's '__all__' and render(mode) quirks, and one PPO iteration."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from formation_env.integrations.rllib import FormationRLlibEnv, ppo_config

CFG = {"formation": "table3_1", "n_followers": 2, "leader": "vc_wc",
       "leader_info": "communicated", "max_cycles": 30}


def test_all_key_does_not_leak_into_the_env():
    env = FormationRLlibEnv(CFG)
    obs, _ = env.reset(seed=0)
    acts = {a: np.zeros(2, np.float32) for a in obs}
    _, _, term, trunc, _ = env.step(acts)
    assert term["__all__"] is False and trunc["__all__"] is False
    # the env's own next dicts are fresh: no '__all__' carried over, only agent keys
    _, _, term2, trunc2, _ = env.par_env.step(acts)
    assert set(term2) == set(trunc2) == {"follower_0", "follower_1"}
    for _ in range(28):
        _, _, term, trunc, _ = env.step(acts)
    assert trunc["__all__"] is True and not term["__all__"]


def test_render_takes_no_mode_argument():
    env = FormationRLlibEnv({**CFG, "render_mode": "rgb_array"})
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.close()


@pytest.mark.slow
def test_one_rllib_training_iteration():
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        algo = ppo_config(CFG, env_runners=0, batch_size=200, epochs=1, seed=0).build_algo()
        res = algo.train()
        assert res["env_runners"]["num_env_steps_sampled_lifetime"] >= 200
        algo.stop()
    finally:
        ray.shutdown()
