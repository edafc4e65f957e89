"""The package's structure (issue 16): no import cycle among its modules, and production code
never imports the test oracle (``normalgrasp.reference``)."""

import ast
from pathlib import Path

import normalgrasp

PACKAGE = Path(normalgrasp.__file__).resolve().parent


def module_imports() -> dict:
    """``module name -> set of package modules it imports``, imports inside functions included
    (``from . import __version__`` of the package itself is not counted: it imports nothing else)."""
    names = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("normalgrasp", *path.relative_to(PACKAGE).with_suffix("").parts)
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {}
    for name, path in names.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                found = [f"{base}.{a.name}" if f"{base}.{a.name}" in names else base for a in node.names
                         if not (base == "normalgrasp" and a.name == "__version__")]
            else:
                continue
            for target in found:
                while target and target not in names:
                    target = target.rsplit(".", 1)[0] if "." in target else ""
                if target and target != name:
                    targets.add(target)
        graph[name] = targets
    return graph


def cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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


def test_the_cycle_finder_finds_a_known_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_inside_the_package():
    graph = module_imports()
    assert "normalgrasp.errors" in graph["normalgrasp.config"]  # the finder sees relative imports
    assert "normalgrasp.frames" in graph["normalgrasp.sim.trial"]  # and parent-package ones
    assert cycles(graph) == []


def test_production_code_does_not_import_the_test_oracle():
    importers = sorted(m for m, targets in module_imports().items() if "normalgrasp.reference" in targets)
    assert importers == []
