"""The package's import graph: layers in one direction, no cycles, no private names across modules.

Read from the source with ``ast`` (every import, also those inside functions), so a lazy import that
reaches back up a layer fails here just as a top-level one does.
"""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "pneuforce"
#: lower layers first; a module may import only from its own layer or those before it
LAYERS = ("errors", "outputs", "jsonio", "budget", "threads", "fastcall", "jit", "units", "specfile", "model",
          "analysis", "control", "design", "batch", "app")


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path):
    """``(target module, imported names, line)`` of every pneuforce import in ``path``."""
    mod = _module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "pneuforce":
                continue
            names = [a.name for a in node.names]
            if node.module is None:  # from . import x: the names are modules
                for n in names:
                    yield f"{target}.{n}", [], node.lineno
            else:
                yield target, names, node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "pneuforce":
                    yield a.name, [], node.lineno


MODULES = {_module_name(p): p for p in PKG.rglob("*.py")}


def _layer(mod: str) -> int:
    parts = mod.split(".")
    if len(parts) == 1:  # the package itself: the top, it re-exports everything
        return len(LAYERS)
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else len(LAYERS)


def _resolve(target: str) -> str:
    while target not in MODULES and "." in target:
        target = target.rsplit(".", 1)[0]
    return target


@pytest.mark.parametrize("mod", sorted(m for m in MODULES if m not in ("pneuforce", "pneuforce.__main__")))
def test_imports_point_down_the_layers(mod):
    for target, names, line in _imports(MODULES[mod]):
        t = _resolve(target)
        assert _layer(t) <= _layer(mod), f"{mod}:{line} imports {t}, a layer above it"
        own_package_init = MODULES[mod].name == "__init__.py" and t.rsplit(".", 1)[0] == mod.rsplit(".", 1)[0]
        if t != "pneuforce" and not own_package_init:
            private = [n for n in names if n.startswith("_") and n != "__version__"]
            assert not private, f"{mod}:{line} imports private name(s) {private} from {t}"


def test_no_import_cycles():
    graph = {m: {_resolve(t) for t, _, _ in _imports(p)} - {m} for m, p in MODULES.items() if m != "pneuforce"}
    graph = {m: {t for t in ts if t in graph} for m, ts in graph.items()}
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for t in graph[m]:
            if state.get(t) == 1:
                cycle = stack[stack.index(t):] + [t] if t in stack else [m, t]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t, stack + [t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_the_public_names_import_from_the_package():
    """Each public name of the package is the object of the module the lazy table names (not another of the same
    name), every name of ``__all__`` is in the table, and the table holds no name ``__all__`` leaves out."""
    import importlib

    import pneuforce

    assert set(pneuforce.__all__) == set(pneuforce._LAZY)
    for name in pneuforce.__all__:
        module = importlib.import_module(f"pneuforce.{pneuforce._LAZY[name]}")
        assert getattr(pneuforce, name) is getattr(module, name), name
        assert name in getattr(module, "__all__", [name]), f"{name} is not public in pneuforce.{pneuforce._LAZY[name]}"


def test_functions_and_modules_stay_readable():
    """No function over 80 lines of code (its docstring not counted) and no module over 600 lines, unless its
    docstring gives the reason (a line starting "Long because"): issue 25's rule for the next maintainers."""
    import ast as _ast

    long_functions, long_modules = [], []
    for path in PKG.rglob("*.py"):
        if "vendor" in path.parts:
            continue
        text = path.read_text(encoding="utf-8")
        tree = _ast.parse(text)
        if len(text.splitlines()) > 600 and "Long because" not in (_ast.get_docstring(tree) or ""):
            long_modules.append(str(path.relative_to(PKG)))
        for node in _ast.walk(tree):
            if isinstance(node, _ast.FunctionDef | _ast.AsyncFunctionDef):
                doc = _ast.get_docstring(node) or ""
                body = node.body[1:] if doc else node.body
                code = (body[-1].end_lineno - body[0].lineno + 1) if body else 0
                if code > 80 and "Long because" not in doc:
                    long_functions.append(f"{path.relative_to(PKG)}:{node.name} ({code} lines)")
    assert not long_functions and not long_modules, (long_functions, long_modules)
