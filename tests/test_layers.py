"""Architecture: every package imports only packages of its own layer or below, and no modules import each other.

The layers, lowest first (README, docs/walking.md). An import inside a function counts like one at the top:
a lazy import that reaches up is still a dependency that reaches up. Plotting is the one side layer: ``viz``
draws results duck-typed and imports nothing of the package but ``errors``, so a result's ``.plot()``
delegating to it is a downward import.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "src" / "underwalk"

LAYERS = [
    {"errors"},
    {"limits"},
    {"_validate"},
    {"progress"},
    {"viz"},
    {"model"},
    {"robots"},
    {"constraints"},
    {"control"},
    {"hybrid"},
    {"analysis", "export", "sim"},
    {"embedding", "design"},
    {"scenario"},
    {"walking"},
    {"studies", "report", "web"},
    {"cli"},
    {"__main__", "__init__"},
]
LEVEL = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _module_name(path: Path, root: Path = ROOT) -> list[str]:
    return list(path.relative_to(root).with_suffix("").parts)


def _imports(path: Path, root: Path = ROOT):
    """(target module parts, line, at top level) of every underwalk import in a file."""
    parts = _module_name(path, root)
    package = parts[:-1] if path.name != "__init__.py" else parts[:-1]
    tree = ast.parse(path.read_text())
    top = set(id(n) for n in tree.body)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                mod = base + (node.module.split(".") if node.module else [])
                if node.module is None:
                    for a in node.names:
                        yield base + [a.name], node.lineno, id(node) in top
                    continue
                yield mod, node.lineno, id(node) in top
            elif node.module and node.module.split(".")[0] == "underwalk":
                yield node.module.split(".")[1:], node.lineno, id(node) in top
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "underwalk":
                    yield a.name.split(".")[1:], node.lineno, id(node) in top


def _sources(root: Path = ROOT):
    return [p for p in root.rglob("*.py") if "template" not in p.name]


def test_every_package_has_a_layer():
    names = {_module_name(p)[0] for p in _sources()}
    assert names <= set(LEVEL), f"packages without a layer: {sorted(names - set(LEVEL))}"


def _upward(root: Path = ROOT) -> list[str]:
    bad = []
    for p in _sources(root):
        src = _module_name(p, root)[0]
        for target, line, _ in _imports(p, root):
            if not target or target[0] not in LEVEL or target[0] == src:
                continue
            if LEVEL[target[0]] > LEVEL[src]:
                bad.append(f"{p.relative_to(root)}:{line}: {src} imports {'.'.join(target)}")
    return bad


def test_imports_only_reach_down():
    bad = _upward()
    assert not bad, "imports reaching up a layer:\n" + "\n".join(bad)


def _cycles(root: Path = ROOT) -> list[str]:
    graph: dict[str, set[str]] = {}
    modules = {".".join(_module_name(p, root)): p for p in _sources(root)}
    for name, p in modules.items():
        deps = set()
        for target, _, at_top in _imports(p, root):
            if not at_top:
                continue          # a function-level import runs after both modules exist
            for k in range(len(target), 0, -1):
                cand = ".".join(target[:k])
                if cand in modules and cand != name:
                    deps.add(cand)
                    break
                if cand + ".__init__" in modules and cand + ".__init__" != name:
                    deps.add(cand + ".__init__")
                    break
        graph[name] = deps
    state: dict[str, int] = {}
    cycles = []

    def visit(n, path):
        state[n] = 1
        for d in graph.get(n, ()):
            if state.get(d) == 1:
                cycles.append(" -> ".join(path[path.index(d):] + [d]) if d in path else f"{n} -> {d}")
            elif d not in state:
                visit(d, path + [d])
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n, [n])
    # a package's __init__ importing its own modules (which import siblings) is not a cycle of two modules
    return [c for c in cycles if not all(part.endswith("__init__") or "." not in part for part in c.split(" -> "))]


def test_no_import_cycles_between_modules():
    real = _cycles()
    assert not real, "import cycles:\n" + "\n".join(real)


def test_the_checks_can_fail(tmp_path):
    # a small package with one import reaching up (model -> cli) and one cycle (sim.a <-> sim.b)
    for rel, text in {"model/__init__.py": "", "model/k.py": "from ..cli import main\n", "cli/__init__.py": "",
                      "cli/main.py": "", "sim/__init__.py": "", "sim/a.py": "from . import b\n",
                      "sim/b.py": "from .a import x\n"}.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert _upward(tmp_path) == ["model/k.py:1: model imports cli"]
    assert any("sim.a" in c and "sim.b" in c for c in _cycles(tmp_path))
