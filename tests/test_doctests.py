"""The docstring examples of every formation_env module run as written (doctest)."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil

import pytest

import formation_env

#: Modules whose examples have their own test (the SB3 example trains PPO for 10,000
#: steps: tests/formation_env/integrations/test_sb3_docstring.py), or that only alias.
ELSEWHERE = {"formation_env.integrations.sb3", "formation_env.sb3", "formation_env.supersuit",
             "formation_env.features"}  # fmt: skip
#: Modules that must keep examples (a test that silently finds none proves nothing).
WITH_EXAMPLES = {
    "formation_env",
    "formation_env.env",
    "formation_env.gif",
    "formation_env.kinematics",
    "formation_env.registry",
    "formation_env.render",
    "formation_env.robot",
}
MODULES = sorted(
    {"formation_env"}
    | {m.name for m in pkgutil.walk_packages(formation_env.__path__, "formation_env.")}
    - ELSEWHERE
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # an example that writes a file writes it here
    try:
        module = importlib.import_module(name)
    except ImportError as exc:  # an integration whose library is not installed
        if not name.startswith("formation_env.integrations."):
            raise  # the core imports no optional library: a broken import is a failure
        pytest.skip(f"{name}: {exc}")
    # the module's docstring, then what it defines (not what it imported: a library's
    # module may fail the finder's probes, as supersuit's __getattr__ does)
    tests = doctest.DocTestFinder(recurse=False).find(module, name)
    finder = doctest.DocTestFinder()
    for attr, obj in sorted(vars(module).items()):
        if inspect.ismodule(obj) or not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        if obj.__module__ == name:
            tests += finder.find(obj, f"{name}.{attr}", module=module, globs=vars(module))
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in tests:
        if test.examples:
            runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples of {name} failed"
    if name in WITH_EXAMPLES:
        assert result.attempted > 0, f"{name} has lost its examples"
