"""The import layers, read from the source (an AST walk; nothing is imported).

The packages stand on one another in this order; a module may import its own layer and
the layers below it, never one above:

====  ===========================================  ==========================================
layer  packages                                     may also import
====  ===========================================  ==========================================
0      ``formation_env`` (the simulator and env)    its declared dependencies only (no RL
                                                    library)
1      ``controllers``, ``estimators``              ``formation_env``; not each other
2      ``formation_env.integrations``               1 and 0, and the RL libraries
3      ``baselines``                                2, 1, 0, RL libraries
4      ``examples``, ``benchmarks``                 anything above, and each other's scripts
====  ===========================================  ==========================================

The deprecated aliases ``formation_env.sb3`` / ``supersuit`` / ``features`` belong to the
integration layer they point to. Every import counts: module-level, inside functions,
and under ``if TYPE_CHECKING:`` for the layers; for the cycles, the imports that run
(``TYPE_CHECKING`` blocks left out). An import names the module it loads: ``from a import
b`` is an edge to ``a.b`` when that is a module, else to ``a`` (its ``__init__``); the
parent packages Python loads on the way are not edges.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("formation_env", "controllers", "estimators", "baselines")
SCRIPTS = ("examples", "benchmarks")
RL_LIBRARIES = frozenset(
    {"stable_baselines3", "sb3_contrib", "supersuit", "ray", "torchrl", "tensordict", "torch"}
)
INTEGRATIONS = "formation_env.integrations"
DEPRECATED_ALIASES = frozenset(
    {"formation_env.sb3", "formation_env.supersuit", "formation_env.features"}
)
#: Cycles that another change removes, each with the reason it is still here. Only these
#: may stand; any other cycle fails.
KNOWN_CYCLES: dict[frozenset[str], str] = {}


@dataclass(frozen=True)
class Import:
    source: str  # importing module
    target: str  # an internal module, or the top-level name of an external one
    internal: bool
    runs: bool  # False under `if TYPE_CHECKING:`
    line: int

    def __str__(self) -> str:
        return f"{self.source} (line {self.line}) imports {self.target}"


def _modules() -> dict[str, Path]:
    out = {}
    for top in PACKAGES + SCRIPTS:
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(name: str) -> str | None:
    """The longest prefix of ``name`` that is one of our modules."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in MODULES:
            return cand
    return None


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                for inner in ast.walk(sub):
                    if hasattr(inner, "lineno"):
                        lines.add(inner.lineno)
    return lines


def _imports(module: str) -> list[Import]:
    tree = ast.parse(MODULES[module].read_text(), filename=str(MODULES[module]))
    typing_only = _type_checking_lines(tree)
    out = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package
                pkg = module if _is_package(module) else module.rpartition(".")[0]
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                stem = ".".join([*base, *([node.module] if node.module else [])])
            else:
                stem = node.module or ""
            names = [
                f"{stem}.{a.name}" if f"{stem}.{a.name}" in MODULES else stem for a in node.names
            ]
        for name in names:
            target = _resolve(name)
            internal = target is not None
            out.append(
                Import(
                    module,
                    target if internal else name.split(".")[0],
                    internal,
                    node.lineno not in typing_only,
                    node.lineno,
                )
            )
    return out


IMPORTS = [imp for module in MODULES for imp in _imports(module)]


def _layer(module: str) -> str:
    if (
        module in DEPRECATED_ALIASES
        or module == INTEGRATIONS
        or module.startswith(INTEGRATIONS + ".")
    ):
        return "integrations"
    return module.split(".")[0]


#: Layer → the layers (and "rl" for the RL libraries) it may import besides its own.
ALLOWED = {
    "formation_env": {"formation_env"},
    "controllers": {"controllers", "formation_env"},
    "estimators": {"estimators", "formation_env"},
    "integrations": {"integrations", "formation_env", "controllers", "estimators", "rl"},
    "baselines": {"baselines", "integrations", "formation_env", "controllers", "estimators", "rl"},
    "examples": {*PACKAGES, "integrations", *SCRIPTS, "rl"},
    "benchmarks": {*PACKAGES, "integrations", *SCRIPTS, "rl"},
}


def _upward(imports: list[Import]) -> list[str]:
    bad = []
    for imp in imports:
        have = _layer(imp.source)
        if imp.internal:
            want = _layer(imp.target)
        elif imp.target in RL_LIBRARIES:
            want = "rl"
        elif imp.target in SCRIPTS:  # a script importing a sibling script by name
            want = have
        else:
            continue
        if want not in ALLOWED[have]:
            bad.append(f"{imp} ({have} may not import {want})")
    return bad


def _cycles(imports: list[Import]) -> list[list[str]]:
    graph = nx.DiGraph()
    graph.add_edges_from((i.source, i.target) for i in imports if i.internal and i.runs)
    graph.remove_edges_from(list(nx.selfloop_edges(graph)))  # `from pkg import name` in pkg
    out = []
    for scc in nx.strongly_connected_components(graph):
        if len(scc) > 1:
            cycle = nx.find_cycle(graph.subgraph(scc))
            out.append([a for a, _ in cycle] + [cycle[-1][1]])
    return out


def test_the_walk_sees_every_package_and_the_imports_it_checks():
    assert {
        "formation_env.env",
        "formation_env.integrations.sb3",
        "controllers.expert",
        "estimators.wrappers",
        "baselines.experiment",
        "examples.bc",
    } <= set(MODULES)
    pairs = {(i.source, i.target) for i in IMPORTS}
    # a function-level import and a `from package import submodule` are both seen
    assert ("formation_env.integrations.features", "controllers.feedforward") in pairs
    assert (
        "formation_env.sim",
        "formation_env.kernels",
    ) in pairs  # `from formation_env import kernels`


def test_no_upward_import():
    assert _upward(IMPORTS) == []


def test_formation_env_imports_only_its_declared_dependencies():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    declared = {
        dep.split(">")[0].split("=")[0].split("[")[0].strip().lower().replace("-", "_")
        for dep in meta["project"]["dependencies"]
    }
    # distribution name → import name where they differ
    declared |= {"pygame" for d in declared if d == "pygame_ce"} | {"PIL"}  # PIL: imageio's
    stdlib = set(sys.stdlib_module_names)
    extra = sorted(
        str(i)
        for i in IMPORTS
        if _layer(i.source) == "formation_env"
        and not i.internal
        and i.target not in stdlib
        and i.target not in declared
        and i.target != "__future__"
    )
    assert extra == []


def test_no_import_cycle():
    cycles = [c for c in _cycles(IMPORTS) if frozenset(c) not in KNOWN_CYCLES]
    assert cycles == []


@pytest.mark.parametrize(
    ("source", "target", "runs", "fails"),
    [
        ("formation_env.env", "controllers.expert", True, "upward"),  # the env reaching up
        ("controllers.expert", "baselines.experiment", True, "upward"),
        ("estimators.wrappers", "controllers.expert", True, "upward"),  # sideways in layer 1
        ("formation_env.kinematics", "torch", True, "upward"),  # an RL library in the core
        ("controllers.posture", "controllers.expert", True, "cycle"),  # expert imports posture?
        ("formation_env.kinematics", "formation_env.sim", True, "cycle"),
        ("estimators.wrappers", "estimators", True, "cycle"),  # make_filter from the package
        ("formation_env.kinematics", "formation_env.sim", False, None),  # TYPE_CHECKING only
        ("formation_env.integrations.sb3", "controllers.expert", True, None),  # allowed
    ],
)
def test_the_checks_fail_on_a_planted_import(source, target, runs, fails):
    internal = target in MODULES
    planted = [*IMPORTS, Import(source, target, internal, runs, 0)]
    upward, cycles = _upward(planted), _cycles(planted)
    new_cycles = [c for c in cycles if frozenset(c) not in KNOWN_CYCLES]
    if fails == "upward":
        assert any(f"{source} (line 0) imports {target}" in b for b in upward)
    elif fails == "cycle":
        assert any(source in c and target in c for c in new_cycles), new_cycles
    else:
        assert not _upward(planted) and not new_cycles
