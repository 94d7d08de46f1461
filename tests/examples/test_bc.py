"""Behaviour cloning example: labels come from infos["expert_action"], the actor fits them."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")


def _example(name):
    """The script examples/<name>.py as a module (the examples are not a package)."""
    if name not in sys.modules:
        path = Path(__file__).resolve().parents[2] / "examples" / f"{name}.py"
        spec = importlib.util.spec_from_file_location(name, path)
        sys.modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[name])
    return sys.modules[name]


collect, fit_actor = _example("bc").collect, _example("bc").fit_actor
env_kwargs, make_model = _example("train_sb3_ppo").env_kwargs, _example("train_sb3_ppo").make_model


def test_collect_and_fit_reduce_the_imitation_error():
    torch.set_num_threads(1)
    kw = env_kwargs(max_cycles=40)
    model = make_model(kw, seed=0, num_worlds=1, n_steps=16, batch_size=80)
    transform = model.get_env().transform
    x, y = collect(kw, transform, episodes=2, seed=0)
    assert x.shape == (2 * 40 * 5, 15) and y.shape == (2 * 40 * 5, 2)
    assert np.all(np.abs(y) <= 1.0) and np.abs(y).max() > 0.05
    with torch.no_grad():
        before = float(
            (
                (
                    model.policy.action_net(
                        model.policy.mlp_extractor.forward_actor(torch.as_tensor(x))
                    )
                    - torch.as_tensor(y)
                )
                ** 2
            ).mean()
        )
    after = fit_actor(model, x, y, epochs=20, seed=0)
    assert after < 0.5 * before, (before, after)
