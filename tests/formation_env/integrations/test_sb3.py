"""The native SB3 VecEnv and the SuperSuit adapter: seeding, copies, time limits, PPO runs."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("supersuit")
torch = pytest.importorskip("torch")

from stable_baselines3 import PPO  # noqa: E402

import formation_env  # noqa: E402
from formation_env.integrations.sb3 import FormationSB3VecEnv, sb3_vec_env  # noqa: E402
from formation_env.integrations.supersuit import SuperSuitVecEnv, supersuit_vec_env  # noqa: E402

KW = {"formation": "table3_1", "n_followers": 3, "leader": "vc_wc", "leader_info": "communicated"}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _params(model: PPO) -> np.ndarray:
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def _train(make, seed: int, steps: int = 2000) -> PPO:
    venv = make()
    model = PPO("MlpPolicy", venv, n_steps=50, batch_size=150, n_epochs=2, seed=seed,
                device="cpu", verbose=0)
    model.learn(steps)
    assert model.num_timesteps >= steps
    return model


def _native(features: str = "tracking") -> FormationSB3VecEnv:
    return sb3_vec_env(4, features=features, max_cycles=120, **KW)


def _supersuit(features: str = "tracking") -> SuperSuitVecEnv:
    return supersuit_vec_env(4, features=features, max_cycles=120, **KW)


# ------------------------------------------------------------------ PPO runs
@pytest.mark.slow
@pytest.mark.parametrize("make", [_native, _supersuit], ids=["native", "supersuit"])
def test_ppo_2000_steps_same_seed_same_parameters(make):
    a, b = _train(make, 3), _train(make, 3)
    np.testing.assert_array_equal(_params(a), _params(b))
    c = _train(make, 4)
    assert not np.array_equal(_params(a), _params(c))


@pytest.mark.slow
def test_native_and_supersuit_train_identically():
    """Copy k of SuperSuit (seeded s + k) is world k of the vector env: same PPO result."""
    np.testing.assert_allclose(_params(_train(_native, 5)), _params(_train(_supersuit, 5)),
                               rtol=0, atol=1e-5)


# ------------------------------------------------------------------ seeding, copies
@pytest.mark.parametrize("make", [_native, _supersuit], ids=["native", "supersuit"])
def test_seed_returns_world_seeds_and_copies_differ(make):
    venv = make()
    seeds = venv.seed(11)
    assert seeds == [11 + i // 3 for i in range(12)]
    obs = venv.reset()
    assert obs.shape == (12, venv.observation_space.shape[0])
    worlds = obs.reshape(4, 3, -1)
    for k in range(1, 4):  # each copy/world starts from its own seed
        assert not np.allclose(worlds[0], worlds[k])
    venv.seed(11)
    np.testing.assert_array_equal(venv.reset(), obs)


def test_unseeded_supersuit_copies_differ_even_when_cloned_after_reset():
    """SuperSuit clones one env; a reset before cloning must not make the copies equal."""
    import supersuit as ss

    par = formation_env.parallel_env(max_cycles=120, **KW)
    par.reset(seed=0)  # RNG state now cloned into every copy
    concat = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(par), 3, num_cpus=0,
                                   base_class="stable_baselines3")
    venv = SuperSuitVecEnv(concat, par, features="raw")
    worlds = venv.reset().reshape(3, 3, -1)
    assert not np.allclose(worlds[0], worlds[1])
    assert not np.allclose(worlds[1], worlds[2])


def test_plain_supersuit_recipe_has_no_seed():
    """The defect the adapter exists for (SuperSuit 3.11.0): ConcatVecEnv has no seed."""
    import supersuit as ss

    par = formation_env.parallel_env(max_cycles=120, **KW)
    concat = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(par), 2, num_cpus=0,
                                   base_class="stable_baselines3")
    with pytest.raises(AttributeError):
        concat.seed(0)


def test_native_equals_supersuit_step_for_step():
    nat, sup = _native(), _supersuit()
    nat.seed(2)
    sup.seed(2)
    np.testing.assert_array_equal(nat.reset(), sup.reset())
    rng = np.random.default_rng(0)
    for _ in range(130):  # crosses one auto-reset at max_cycles = 120
        act = rng.uniform(-1, 1, (12, 2)).astype(np.float32)
        o1, r1, d1, i1 = nat.step(act)
        o2, r2, d2, i2 = sup.step(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_allclose(r1, r2, rtol=1e-6)
        np.testing.assert_array_equal(d1, d2)


# ------------------------------------------------------------------ time limit
@pytest.mark.parametrize("make", [_native, _supersuit], ids=["native", "supersuit"])
def test_truncation_sets_time_limit_flag_and_terminal_observation(make):
    venv = make()
    venv.seed(0)
    venv.reset()
    act = np.zeros((venv.num_envs, 2), np.float32)
    total = np.zeros(venv.num_envs)
    for t in range(1, 120):
        _, rewards, dones, infos = venv.step(act)
        total += rewards
        assert not dones.any(), f"done at step {t} before max_cycles"
        assert all("TimeLimit.truncated" not in i for i in infos)
    last_obs = venv.transform(_last_raw(venv))
    obs, rewards, dones, infos = venv.step(act)
    total += rewards
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == 120
        assert info["episode"]["r"] == pytest.approx(total[i], rel=1e-6)  # as Monitor logs it
        assert info["terminal_observation"].shape == obs[i].shape
        assert not np.array_equal(info["terminal_observation"], obs[i])  # obs is the new episode
    assert last_obs.shape == obs.shape


def _last_raw(venv):
    if isinstance(venv, FormationSB3VecEnv):
        return venv._last_raw.reshape(venv.num_envs, -1)
    return np.stack([np.stack(list(v.par_env.sim.observations()[0])) for v in
                     venv.concat.vec_envs]).reshape(venv.num_envs, -1)


def test_termination_is_not_a_time_limit():
    """Ending by collision (terminate_on_collision) gives TimeLimit.truncated False."""
    venv = sb3_vec_env(2, scenario="corridor", max_cycles=400, terminate_on_collision=True,
                       leader="stop")
    venv.seed(0)
    venv.reset()
    act = np.tile([1.0, 0.0], (venv.num_envs, 1)).astype(np.float32)  # into a wall
    for _ in range(400):
        _, _, dones, infos = venv.step(act)
        if dones.any():
            break
    assert dones.any(), "no collision within 400 steps"
    assert not dones.all(), "both worlds ended together: cannot tell the worlds apart"
    flags = [infos[i]["TimeLimit.truncated"] for i in np.flatnonzero(dones)]
    assert flags and not any(flags)
    assert all(infos[i] == {} for i in np.flatnonzero(~dones))


# ------------------------------------------------------------------ errors, checks
def test_errors():
    venv = _native()
    with pytest.raises(ValueError, match="seed must be an int or None"):
        venv.seed("zero")  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="call reset"):
        venv.step(np.zeros((venv.num_envs, 2)))
    venv.reset()
    with pytest.raises(ValueError, match=r"actions must have shape \(12, 2\)"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="features must be one of"):
        sb3_vec_env(1, features="pixels", **KW)
    with pytest.raises(ValueError, match="needs the leader's velocity"):
        sb3_vec_env(1, features="tracking", formation="table3_1", leader_info="measured")
    with pytest.raises(ValueError, match="num_worlds must be an int >= 1"):
        sb3_vec_env(0)
    with pytest.raises(ValueError, match="venv must be a FormationVectorEnv"):
        FormationSB3VecEnv(object())


def test_sb3_check_env_on_single_agent_view():
    from stable_baselines3.common.env_checker import check_env

    from formation_env.single import SingleAgentEnv

    check_env(SingleAgentEnv(max_cycles=50, **KW), warn=True)


def test_vec_env_checker_passes_on_native():
    from stable_baselines3.common.vec_env import VecMonitor

    venv = VecMonitor(_native())
    venv.seed(0)
    venv.reset()
    obs, rew, dones, infos = venv.step(np.zeros((venv.num_envs, 2), np.float32))
    assert obs.shape == (12, 15) and rew.shape == (12,) and len(infos) == 12
    assert venv.get_attr("num_agents") == [3] * 12


# ------------------------------------------------------------------ field selection
def test_field_selection_picks_named_elements_in_order():
    from formation_env.integrations.sb3 import FieldSelection
    from formation_env.vector import FormationVectorEnv

    env = FormationVectorEnv(2, ego_obs=True, max_cycles=20, **KW)
    sel = FieldSelection.for_env(["leader_ego[3:5]", "slot_ego", "velocity[1]"], env)
    obs, _ = env.reset(seed=3)
    L = env.obs_layout
    want = np.concatenate(
        [obs[..., L["leader_ego"]][..., 3:5], obs[..., L["slot_ego"]],
         obs[..., L["velocity"]][..., 1:2]], axis=-1,
    )
    np.testing.assert_array_equal(sel(obs), want)
    assert sel.space.shape == (5,)
    np.testing.assert_array_equal(sel.space.low[2:4], env.single_observation_space.low[L["slot_ego"]])
    venv = sb3_vec_env(2, fields=["slot_ego", "leader_ego"], ego_obs=True, max_cycles=20, **KW)
    assert venv.observation_space.shape == (7,) and venv.reset().shape == (6, 7)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        (["slot_ego", "nope"], r"unknown observation field 'nope'.*sonar \(16\).*slot_ego \(2\)"),
        (["slot_ego[2]"], r"'slot_ego' has 2 elements"),
        (["velocity", "velocity[1]"], "select an element twice"),
        ([], "non-empty list"),
    ],
)
def test_field_selection_errors(fields, message):
    with pytest.raises(ValueError, match=message):
        sb3_vec_env(1, fields=fields, ego_obs=True, **KW)


def test_fields_need_raw_features():
    with pytest.raises(ValueError, match="features must be 'raw', got 'tracking'"):
        sb3_vec_env(1, features="tracking", fields=["slot"], **KW)


def test_saved_model_round_trips_its_field_selection(tmp_path):
    from formation_env.integrations.sb3 import (
        FieldSelection,
        NormalizedTransform,
        SB3Policy,
        save_metadata,
    )
    from formation_env.vector import FormationVectorEnv

    fields = ["slot_ego", "leader_ego[3:5]", "velocity"]
    venv = sb3_vec_env(2, fields=fields, ego_obs=True, max_cycles=20, **KW)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=24, seed=0, device="cpu")
    path = tmp_path / "m.zip"
    model.save(str(path))
    norm = {"mean": [0.5] * 6, "var": [4.0] * 6, "clip": 10.0, "epsilon": 1e-8}
    save_metadata(path, {"features": "raw", "fields": fields, "obs_norm": norm})
    env = FormationVectorEnv(2, ego_obs=True, max_cycles=20, **KW)
    pol = SB3Policy.load(path, env)
    assert isinstance(pol.transform, NormalizedTransform)
    assert isinstance(pol.transform.base, FieldSelection) and pol.transform.base.fields == fields
    obs, _ = env.reset(seed=5)
    x = pol.transform(obs)
    np.testing.assert_allclose(x, (venv.transform(obs) - 0.5) / 2.0, rtol=1e-6)
    want, _ = model.predict(x.reshape(-1, 6), deterministic=True)
    np.testing.assert_allclose(pol.act_batch(obs).reshape(-1, 2), np.clip(want, -1, 1))


def test_a_fixed_obs_norm_scales_the_selected_fields_in_the_vec_env():
    fields = ["slot_ego", "velocity"]
    norm = {"mean": [0.0] * 4, "var": [0.04, 0.04, 0.09, 0.01], "clip": 10.0, "epsilon": 0.0}
    plain = sb3_vec_env(2, fields=fields, ego_obs=True, max_cycles=20, **KW)
    scaled = sb3_vec_env(2, fields=fields, obs_norm=norm, ego_obs=True, max_cycles=20, **KW)
    plain.seed(4)
    scaled.seed(4)
    a, b = plain.reset(), scaled.reset()
    np.testing.assert_allclose(b, np.clip(a / [0.2, 0.2, 0.3, 0.1], -10, 10), rtol=1e-5)
    assert scaled.observation_space.high.tolist() == [10.0] * 4
    with pytest.raises(ValueError, match=r"obs_norm mean and var must have shape \(4,\)"):
        sb3_vec_env(1, fields=fields, obs_norm={"mean": [0.0], "var": [1.0]}, ego_obs=True, **KW)
