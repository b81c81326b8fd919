"""The package's architecture: no import circle, and every module described in its subpackage."""
import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fenics_fibershell"
pytestmark = pytest.mark.serial


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, modules: set) -> set:
    """The package's modules that ``path`` imports, at module level or inside a
    function, absolutely or relatively."""
    package = module_name(path) if path.stem == "__init__" else module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            if not base.startswith("fenics_fibershell"):
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in modules else base)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in modules)
    return found - {"fenics_fibershell"}


def test_no_module_imports_itself_through_others():
    """Every import, lazy ones included: the module graph has no cycle."""
    paths = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {m: imported_modules(p, set(paths)) - {m} for m, p in paths.items()}
    state = {}

    def visit(m, stack):
        state[m] = "open"
        for n in graph.get(m, ()):
            if state.get(n) == "open":
                cycle = stack[stack.index(n):] + [n]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if n not in state:
                visit(n, stack + [n])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_every_module_is_described_in_its_subpackage():
    """Each subpackage's docstring gives each of its modules one line, and names no other."""
    for init in sorted(PACKAGE.glob("*/__init__.py")):
        described = set(re.findall(r":mod:`\.(\w+)`", ast.get_docstring(ast.parse(init.read_text()))))
        modules = {p.stem for p in init.parent.glob("*.py") if p.stem != "__init__"}
        assert described == modules, f"{init.parent.name}: described {sorted(described)}, present {sorted(modules)}"
