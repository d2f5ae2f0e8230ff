"""Package boundaries: the subpackages of mesa_deploy import each other without a cycle, in layers.

The import graph is read from the source (every ``import`` statement, including the ones inside functions,
which a cycle through a lazy import would otherwise hide); each package documents itself and says what
it exports.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mesa_deploy"
SUBPACKAGES = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())

#: what each algorithm package may import from the rest of mesa_deploy (top-level modules such as
#: errors, config and resources are shared by all)
ALLOWED = {
    "crowd": set(),
    "policy": {"crowd", "nav"},  # stack_policy: the network behind the nav safety filter
    "nav": set(),
    "learn": {"crowd", "policy"},
    "evaluate": {"crowd", "policy", "nav"},  # stack_metrics: visibility on the map
}


def _target(module: str, node: ast.ImportFrom | ast.Import, alias: ast.alias) -> str | None:
    """The ``mesa_deploy.<name>`` an import refers to (its first component below the package), or None."""
    if isinstance(node, ast.Import):
        name = alias.name
    elif node.level == 0:
        name = f"{node.module}.{alias.name}" if node.module else alias.name
    else:
        base = module.split(".")[: -node.level] if module else []
        name = ".".join([*base, *([node.module] if node.module else []), alias.name])
    parts = name.split(".")
    return parts[1] if parts[0] == "mesa_deploy" and len(parts) > 1 else None


def import_graph() -> dict[str, set[str]]:
    """Subpackage (or top-level module) → the other ones it imports."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("").parts  # ("mesa_deploy", "crowd", "world")
        if len(rel) == 2 and rel[1] == "__init__":
            continue  # the root package's own __init__
        owner = rel[1].removesuffix(".py")
        # a relative import resolves against the module's package: its dotted name minus the last part
        # (for ``pkg/__init__.py`` that name is ``pkg.__init__``, whose package is ``pkg``)
        module = ".".join(rel)
        edges = graph.setdefault(owner, set())
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import | ast.ImportFrom):
                for alias in node.names:
                    target = _target(module, node, alias)
                    if target is not None and target != owner:
                        edges.add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle as a list of nodes (first = last), or None for an acyclic graph (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_find_cycle_sees_a_cycle_and_a_dag():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_relative_and_lazy_imports():
    graph = import_graph()
    assert "crowd" in graph["policy"]  # policy/value_policy.py: from ..crowd.world import ...
    assert "errors" in graph["crowd"]  # crowd/scenarios.py: from ..errors import ScenarioError
    assert {"evaluate", "nav", "policy"} <= graph["nodes"]


def test_no_import_cycle_between_subpackages():
    graph = import_graph()
    assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph) or [])}"


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_algorithm_packages_import_only_their_layer(package):
    graph = import_graph()
    subpackages = set(SUBPACKAGES)
    assert graph[package] & subpackages <= ALLOWED[package], graph[package] & subpackages


@pytest.mark.parametrize("package", SUBPACKAGES)
def test_package_docstring_and_exports(package):
    mod = importlib.import_module(f"mesa_deploy.{package}")
    doc = (mod.__doc__ or "").strip()
    assert len(doc.split()) >= 12 and doc != f"{package} subpackage.", (
        f"mesa_deploy.{package} needs a docstring"
    )
    exported = getattr(mod, "__all__", None)
    assert exported, f"mesa_deploy.{package} has no __all__"
    for name in exported:
        assert importlib.util.find_spec(f"mesa_deploy.{package}.{name}") is not None or hasattr(mod, name), (
            name
        )
