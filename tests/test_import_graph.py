"""No import cycle between sphflow's modules (shared/DESIGN.md: no two modules import each other).

The graph is read from the source with ast, not by importing: every ``import`` and ``from ...
import`` anywhere in a module counts, the ones inside functions too (a cycle closed by a
function-level import still ties the two modules together; it only defers the failure to run
time). An edge goes to the module named; ``from package import name`` goes to the submodule
``package.name`` where there is one, else to the package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import sphflow

PACKAGE_DIR = Path(sphflow.__file__).resolve().parent


def module_names(package_dir: Path = PACKAGE_DIR) -> dict[str, Path]:
    """Dotted module name -> source file, for every .py file of the package."""
    names = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = list(path.relative_to(package_dir.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        names[".".join(parts)] = path
    return names


def imports_of(name: str, path: Path, modules: set[str]) -> set[str]:
    """The package's modules that module ``name`` (source ``path``) imports, anywhere in it."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                here = name.split(".") if is_package else name.split(".")[:-1]
                base = ".".join(here[: len(here) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            # "from package import name": the submodule package.name where there is one, else
            # the package (whose __init__ defines name)
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            # "import sphflow.a.b" names sphflow.a.b; keep the longest prefix that is a module
            parts = target.split(".")
            while parts and ".".join(parts) not in modules:
                parts.pop()
            if parts and ".".join(parts) != name:
                found.add(".".join(parts))
    return found


def import_graph(package_dir: Path = PACKAGE_DIR) -> dict[str, set[str]]:
    names = module_names(package_dir)
    return {name: imports_of(name, path, set(names)) for name, path in names.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_function_level_and_relative_imports():
    graph = import_graph()
    assert "sphflow.config" in graph["sphflow.cli"]  # imported inside a function of cli.py
    assert "sphflow.study.cli" in graph["sphflow.cli"]  # "from .study.cli import ..." at the top
    assert "sphflow.sph.state" in graph["sphflow.sph.equations"]  # "from .state import ..."


def test_no_import_cycle_between_the_packages_modules():
    assert cycles(import_graph()) == []


def test_nothing_but_the_entry_point_imports_the_command_line():
    """cli.py parses and prints; the pipeline and everything else call functions, not main([...])."""
    assert {name for name, imports in import_graph().items() if "sphflow.cli" in imports} == {"sphflow.__main__"}


def test_a_cycle_is_found(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("def f():\n    from .sub import b\n")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "b.py").write_text("from .. import a\n")
    assert cycles(import_graph(package)) == [["pkg.a", "pkg.sub.b"]]
