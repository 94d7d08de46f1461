"""TorchRL's own PettingZooWrapper runs the env unchanged (no adapter of ours)."""

from __future__ import annotations

from types import SimpleNamespace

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


# ---------------------------------------------------------------- the batched bridge
from formation_env.integrations.torchrl import GROUP, torchrl_env  # noqa: E402
from formation_env.vector import FormationVectorEnv  # noqa: E402

FIELDS = ["slot_ego", "leader_ego", "velocity"]
BKW = {**KW, "leader_info": "communicated", "ego_obs": True}


def test_bridge_specs_keys_and_shapes():
    env = torchrl_env(4, fields=FIELDS, **BKW)
    check_env_specs(env, seed=0)
    td = env.rollout(5)
    assert td.batch_size == (4, 5)
    assert td[GROUP, "observation"].shape == (4, 5, 3, 9)  # 2 + 5 + 2 inputs
    assert td[GROUP, "action"].shape == (4, 5, 3, 2)
    for key in ("reward", "done", "terminated", "truncated"):
        assert td["next", GROUP, key].shape == (4, 5, 3, 1)
    assert td["next", "done"].shape == (4, 5, 1)
    assert td["state"].shape == (4, 5, 20)  # [x, y, θ, v, ω] × (leader + 3)


def test_bridge_is_the_vector_env_with_every_episode_end_visible():
    """Same actions, same worlds: observations, rewards and state() are the vector env's;
    an ended world shows its last observation in ``next`` and its new first one after
    the collector's partial reset."""
    kw = {**BKW, "max_cycles": 7}
    env = torchrl_env(2, fields=FIELDS, **kw)
    env.set_seed(11)
    gen = torch.Generator().manual_seed(0)
    acts = torch.rand((18, 2, 3, 2), generator=gen) * 2 - 1
    steps, td = [], env.reset()
    for a in acts:  # what a collector does
        td.set((GROUP, "action"), a)
        out, td = env.step_and_maybe_reset(td)
        steps.append(out)
    td = torch.stack(steps, dim=1)
    ref = FormationVectorEnv(2, **kw)
    obs, _ = ref.reset(seed=11)
    sel = env.transform
    ends = 0
    for t in range(18):
        np.testing.assert_array_equal(td[GROUP, "observation"][:, t].numpy(), sel(obs))
        obs, rew, term, trunc, info = ref.step(acts[t].numpy().astype(np.float64))
        np.testing.assert_allclose(td["next", GROUP, "reward"][:, t, :, 0].numpy(), rew,
                                   rtol=1e-6)
        np.testing.assert_array_equal(td["next", "state"][:, t].numpy(), ref.state())
        done = info["done"]
        np.testing.assert_array_equal(td["next", "done"][:, t, 0].numpy(), done)
        last = info["final_obs"] if done.any() else obs
        np.testing.assert_array_equal(td["next", GROUP, "observation"][:, t].numpy(), sel(last))
        ends += int(done.sum())
    assert ends == 4  # two episodes of 7 steps ended in each world


def test_bridge_refuses_a_partial_reset_of_a_running_world():
    env = torchrl_env(2, fields=FIELDS, **BKW)
    td = env.reset()
    td["_reset"] = torch.tensor([[True], [False]])
    with pytest.raises(ValueError, match=r"worlds \[0\] asked for a reset have not ended"):
        env.reset(td)


def test_bridge_refuses_a_learning_leader():
    venv = FormationVectorEnv(1, n_followers=2, leader="agent")
    from formation_env.integrations.torchrl import FormationTorchRLEnv

    with pytest.raises(ValueError, match="'followers' group holds followers only"):
        FormationTorchRLEnv(venv)
    with pytest.raises(ValueError, match=r"venv must be a FormationVectorEnv .* without 'state'"):
        FormationTorchRLEnv(SimpleNamespace(num_envs=1, num_agents=2, obs_layout={}, agents=[]))


def test_the_bridge_needs_no_stable_baselines3():
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['stable_baselines3'] = None\n"  # as if not installed
        "from formation_env.integrations.torchrl import torchrl_env\n"
        "env = torchrl_env(2, n_followers=2, leader='vc_wc', max_cycles=10)\n"
        "print(tuple(env.rollout(3)['next', 'done'].shape[:2]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(2, 3)"  # 2 worlds, 3 steps
