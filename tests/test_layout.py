"""The package's shape: its import graph (every import, at module level or inside a function) has no
cycle, between modules or between their packages, and the layers point one way: the math
(``core``) imports nothing of the package, the models behind the FMUs (``fmu``) only the math (the
Python FMUs carry those two and nothing else), the co-simulation (``sim``) nothing of what uses it."""
import ast
import graphlib
from pathlib import Path

import dipole_fmu

PACKAGE = Path(dipole_fmu.__file__).parent
#: package -> the packages of ours it may import (besides itself)
LAYERS = {"core": set(), "fmu": {"core"},
          "sim": {"errors", "files", "compiler"}}


def _modules():
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        if {"fmu_src", "scenarios", "__pycache__"} & set(rel.parts):
            continue
        modules[".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)] = path
    return modules


def _imports(name, path, modules):
    """The modules of ours that ``name`` imports (a package's own ``__init__`` is left out: a package
    re-exporting its modules is not a dependency)."""
    tree, package = ast.parse(path.read_text()), name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        for target in targets:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name and not name.startswith(target + "."):
                found.add(target)
    return found


def _layer(module):
    return module.split(".")[1] if "." in module else module


def test_the_import_graph_has_no_cycle_and_the_layers_point_one_way():
    modules = _modules()
    graph = {name: _imports(name, path, modules) for name, path in modules.items()}
    assert len(modules) > 60 and sum(map(len, graph.values())) > 150  # (the graph was read)
    graphlib.TopologicalSorter(graph).prepare()  # raises CycleError naming a cycle
    packages = {}
    for name, targets in graph.items():
        packages.setdefault(_layer(name), set()).update(_layer(t) for t in targets if _layer(t) != _layer(name))
    graphlib.TopologicalSorter(packages).prepare()
    for layer, allowed in LAYERS.items():
        assert packages[layer] <= allowed, (layer, packages[layer] - allowed)


def test_no_module_imports_another_modules_private_names():
    modules = _modules()
    found = []
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("dipole_fmu")):
                found += [f"{name}: {a.name}" for a in node.names if a.name.startswith("_") and a.name != "__version__"]
    assert found == []
