"""The integration modules' old import paths still work, with a DeprecationWarning."""

from __future__ import annotations

import importlib
import sys

import pytest


@pytest.mark.parametrize("name", ["features", "sb3", "supersuit"])
def test_old_path_warns_and_gives_the_moved_module(name):
    if name != "features":
        pytest.importorskip("stable_baselines3")
        pytest.importorskip("supersuit")
    moved = importlib.import_module(f"formation_env.integrations.{name}")
    sys.modules.pop(f"formation_env.{name}", None)
    with pytest.warns(
        DeprecationWarning,
        match=rf"formation_env\.{name} moved to formation_env\.integrations\.{name}",
    ):
        old = importlib.import_module(f"formation_env.{name}")
    assert old is moved
    assert sys.modules[f"formation_env.{name}"] is moved
