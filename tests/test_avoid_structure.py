"""The avoid/ package: every module imports alone, no import cycles, no lazy imports of the
package's own modules, no private names taken from another module."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "toolkit" / "avoid"
MODULES = sorted(p.stem for p in PKG.glob("*.py") if p.stem != "__init__")


def _imports(name: str):
    """(module-level toolkit imports as module names, function-level toolkit imports, private names)."""
    tree = ast.parse((PKG / f"{name}.py").read_text())
    top, lazy, private = set(), [], []
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom) or node.level == 0:
            continue
        base = ("toolkit.avoid" if node.level == 1 else "toolkit") + (f".{node.module}" if node.module else "")
        (top.add(base) if node in tree.body else lazy.append(base))
        private += [f"{base}.{a.name}" for a in node.names if a.name.startswith("_")]
    return top, lazy, private


@pytest.mark.parametrize("name", MODULES)
def test_module_imports_alone(name):
    root = str(PKG.parent.parent)
    r = subprocess.run([sys.executable, "-c", f"import toolkit.avoid.{name}"], cwd=root, capture_output=True,
                       text=True, env={"PYTHONPATH": root, "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr


def test_no_cycles_no_lazy_no_private():
    graph = {}
    for name in MODULES:
        top, lazy, private = _imports(name)
        assert not lazy, f"{name}: imports toolkit modules inside functions: {lazy}"
        assert not private, f"{name}: imports private names: {private}"
        graph[name] = {m.split(".")[2] for m in top if m.startswith("toolkit.avoid.")}
    # depth-first search for a back edge
    state = {}

    def visit(n, stack):
        state[n] = 1
        for m in graph.get(n, ()):
            assert state.get(m) != 1, f"import cycle: {' -> '.join(stack + [n, m])}"
            if m not in state:
                visit(m, stack + [n])
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n, [])
