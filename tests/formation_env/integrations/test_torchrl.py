"""TorchRL's own PettingZooWrapper runs the env unchanged (no adapter of ours)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from torchrl.envs import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import formation_env  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested:UserWarning")

KW = {"n_followers": 3, "leader": "vc_wc", "max_cycles": 20}


def test_pettingzoo_wrapper_specs_and_groups():
    env = PettingZooWrapper(env=formation_env.parallel_env(**KW), use_mask=False)
    assert env.group_map == {"follower": ["follower_0", "follower_1", "follower_2"]}
    check_env_specs(env, seed=0)


def test_rollout_is_the_env_stepped_with_the_same_actions():
    wrapped = PettingZooWrapper(env=formation_env.parallel_env(**KW), use_mask=False)
    act = torch.tensor([[0.5, 0.2], [0.3, -0.4], [1.0, 0.0]])
    td = wrapped.rollout(
        25,
        policy=lambda td: td.set(("follower", "action"), act.clone()),
        auto_reset=False,
        tensordict=wrapped.reset(seed=7),  # keyword arguments reach the env's reset
    )
    assert td.shape == (20,)  # truncated at max_cycles, all agents together
    assert bool(td["next", "truncated"][-1]) and not bool(td["next", "terminated"].any())

    plain = formation_env.parallel_env(**KW)
    obs, _ = plain.reset(seed=7)
    agents = list(plain.agents)
    np.testing.assert_array_equal(
        td["follower", "observation"][0].numpy(), np.stack([obs[a] for a in agents])
    )
    for t in range(20):
        obs, rew, *_ = plain.step({a: act[i].numpy() for i, a in enumerate(agents)})
        got = td["next", "follower"]
        np.testing.assert_array_equal(got["observation"][t].numpy(), np.stack([obs[a] for a in agents]))
        np.testing.assert_allclose(
            got["reward"][t].numpy().ravel(), [rew[a] for a in agents], rtol=1e-6
        )
