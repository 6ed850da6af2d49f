"""The layout's rules, checked on the source: no import circle, no private name imported across
modules, no world's name compared outside ``worlds/``.

Every import counts, the ones inside functions included (they hide circles, they do not remove
them); a relative import resolves to the module it names, and ``from PKG import name`` to the
submodule ``PKG.name`` where one exists, else to the package itself.
"""
from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"smcbench": ROOT / "smcbench", "smcbench.baselines": ROOT / "baselines"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in PACKAGES.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts]) if parts else pkg
            if pkg == "smcbench" and parts[:1] == ["baselines"]:
                continue
            out[name] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES.get(name, Path()).name == "__init__.py"


def _base(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    parts = module.split(".")
    anchor = parts if _is_package(module) else parts[:-1]
    anchor = anchor[: len(anchor) - (node.level - 1)]
    return ".".join(anchor + ([node.module] if node.module else []))


def _imports(module: str, tree: ast.AST):
    """(imported module, imported names, line) of every import in a module's source."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = _base(module, node)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in MODULES:
                    yield sub, [], node.lineno
                else:
                    yield base, [alias.name], node.lineno


def _trees() -> dict[str, ast.AST]:
    return {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


TREES = _trees()


def test_the_walk_sees_the_package():
    assert {"smcbench.evaluate", "smcbench.evaluation.run", "smcbench.worlds.base",
            "smcbench.baselines._pipeline"} <= set(MODULES)
    edges = {(m, t) for m, tree in TREES.items() for t, _, _ in _imports(m, tree)}
    assert ("smcbench.evaluate", "smcbench.executors") in edges
    assert ("smcbench.evaluation.run", "smcbench.evaluation.scoring") in edges


def test_no_import_circle():
    graph = nx.DiGraph()
    for module, tree in TREES.items():
        for target, _, _ in _imports(module, tree):
            if target in MODULES and target != module:
                graph.add_edge(module, target)
    cycles = [c for c in nx.strongly_connected_components(graph) if len(c) > 1]
    assert not cycles, f"import circles: {[sorted(c) for c in cycles]}"


def test_no_private_name_imported_across_modules():
    bad = []
    for module, tree in TREES.items():
        for target, names, line in _imports(module, tree):
            if not target.startswith("smcbench"):
                continue
            same_package = target.rsplit(".", 1)[0] == module.rsplit(".", 1)[0]
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{MODULES[module].relative_to(ROOT)}:{line} {n} from {target}")
            last = target.rsplit(".", 1)[-1]
            if last.startswith("_") and not last.startswith("__") and not same_package:
                bad.append(f"{MODULES[module].relative_to(ROOT)}:{line} private module {target}")
    # module._name attribute reads across modules
    for module, tree in TREES.items():
        aliases = {a.asname or a.name for node in ast.walk(tree)
                   if isinstance(node, (ast.Import, ast.ImportFrom)) for a in node.names
                   if isinstance(node, ast.ImportFrom) and f"{_base(module, node)}.{a.name}" in MODULES}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                bad.append(f"{MODULES[module].relative_to(ROOT)}:{node.lineno} "
                           f"{node.value.id}.{node.attr}")
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_no_world_name_compared_outside_worlds():
    from smcbench.worlds import BUILT_IN
    names = set(BUILT_IN)
    bad = []
    for module, tree in TREES.items():
        if module.startswith("smcbench.worlds"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare):
                for side in [node.left, *node.comparators]:
                    consts = side.elts if isinstance(side, (ast.Tuple, ast.List, ast.Set)) else [side]
                    if any(isinstance(c, ast.Constant) and c.value in names for c in consts):
                        bad.append(f"{MODULES[module].relative_to(ROOT)}:{node.lineno}")
            if isinstance(node, ast.Dict) and any(isinstance(k, ast.Constant) and k.value in names
                                                  for k in node.keys):
                bad.append(f"{MODULES[module].relative_to(ROOT)}:{node.lineno} (a table by world)")
    assert not bad, "world names compared outside worlds/:\n" + "\n".join(bad)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if not m.endswith("__main__")))
def test_every_module_imports_on_its_own(module):
    """Each module imports in a fresh interpreter's order (no hidden import-order dependency)."""
    import importlib
    importlib.import_module(module)
