"""The ``formation_env.integrations.sb3`` module docstring's example runs, and learns what it says."""

from __future__ import annotations

import doctest

import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

import formation_env.integrations.sb3  # noqa: E402


def test_module_example_learns_exactly_the_steps_it_claims():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        finder = doctest.DocTestFinder(recurse=False)
        (test,) = finder.find(formation_env.integrations.sb3, "formation_env.integrations.sb3")
        assert any("learn(10_000)" in ex.source for ex in test.examples)
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
        result = runner.run(test, clear_globs=False)
    finally:
        torch.set_num_threads(threads)
    assert result.attempted >= 6 and result.failed == 0
    assert test.globs["model"].num_timesteps == 10_000
