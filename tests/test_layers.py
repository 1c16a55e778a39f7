"""The import graph: imports run one way, lab → agents → meta-env → designers → search state /
evaluation → tasks, and no module cycle hides anywhere, function bodies and ``TYPE_CHECKING``
blocks included. Only the project's own modules count (third-party imports are free)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "rf_gym", "agents")
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("tasks", ("envs",)),
    ("evaluation", ("rf_gym.version", "rf_gym.reward", "rf_gym.training", "rf_gym.executors")),
    ("search state", ("rf_gym.search",)),
    ("surrogate", ("rf_gym.surrogate",)),  # an executor fitted on recorded trees
    ("designers", ("rf_gym.designers",)),
    ("meta-env", ("rf_gym.meta", "rf_gym")),
    ("agents", ("agents",)),
    ("lab", ("rf_gym.lab",)),
)
"""Bottom to top; a module belongs to the layer of its longest matching prefix."""


def module_files() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = module_files()


def layer_of(module: str) -> int:
    best, level = -1, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, level = len(prefix), i
    assert level >= 0, f"{module} is in no layer: add it to LAYERS"
    return level


def imports_of(module: str) -> set[str]:
    """Every project module ``module`` imports, anywhere in the file."""
    return imports_in(MODULES[module].read_text()) - {module}


def imports_in(source: str) -> set[str]:
    """Every project module a source imports: module level, function bodies, TYPE_CHECKING."""
    tree = ast.parse(source)
    found: set[str | None] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(_own(alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if sub in MODULES else _own(node.module))
    found.discard(None)
    return found  # type: ignore[return-value]


def _own(name: str) -> str | None:
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in MODULES:
            return candidate
    return None


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_no_import_runs_upward():
    upward = [f"{a} ({LAYERS[layer_of(a)][0]}) imports {b} ({LAYERS[layer_of(b)][0]})"
              for a, deps in GRAPH.items() for b in deps if layer_of(b) > layer_of(a)]
    assert not upward, "imports that run upward:\n" + "\n".join(sorted(upward))


def test_no_import_cycle():
    cycle = _find_cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return stack[stack.index(dep):] + [dep]
            if dep not in state and (found := visit(dep)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


@pytest.mark.parametrize("graph, expected", [
    ({"a": {"b"}, "b": {"a"}}, ["a", "b", "a"]),
    ({"a": {"b"}, "b": {"c"}, "c": set()}, None),
])
def test_the_cycle_finder_finds_cycles(graph, expected):
    assert _find_cycle(graph) == expected


def test_the_checks_see_hidden_imports():
    source = ("from typing import TYPE_CHECKING\nimport numpy\nif TYPE_CHECKING:\n"
              "    from agents import Agent\n"
              "def f():\n    from rf_gym.lab import cli\n    import rf_gym.search.tree as t\n")
    assert imports_in(source) == {"agents", "rf_gym.lab.cli", "rf_gym.search.tree"}
    graph = {**GRAPH, "rf_gym.meta.core": GRAPH["rf_gym.meta.core"] | imports_in(source)}
    assert _find_cycle(graph) is not None  # rf_gym.lab.cli imports the core back
    assert (layer_of("rf_gym.lab.cli") > layer_of("rf_gym.meta.core")
            > layer_of("rf_gym.search.tree"))


def test_folders_show_the_layers():
    """``rf_gym``'s modules live in one folder per layer; only the package's front door and
    its version sit at the top."""
    top = sorted(p.name for p in (ROOT / "rf_gym").glob("*.py"))
    assert top == ["__init__.py", "version.py"], top
