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


@pytest.mark.parametrize(
    ("name", "library", "needs", "extra"),
    [
        ("sb3", "stable_baselines3", "stable-baselines3", "rl"),
        ("supersuit", "supersuit", "supersuit and stable-baselines3", "rl"),
        ("rllib", "ray", r"ray\[rllib\]", "distributed"),
    ],
)
def test_a_missing_library_raises_with_the_install_command(monkeypatch, name, library, needs, extra):
    module = f"formation_env.integrations.{name}"
    monkeypatch.delitem(sys.modules, module, raising=False)
    for loaded in [m for m in sys.modules if m == library or m.startswith(library + ".")]:
        monkeypatch.delitem(sys.modules, loaded)
    monkeypatch.setitem(sys.modules, library, None)  # `import library` now fails
    with pytest.raises(
        ImportError,
        match=rf"{module} needs {needs}: pip install torch==2.13.0 && pip install "
        rf"'formation-env\[{extra}\]'",
    ):
        importlib.import_module(module)
