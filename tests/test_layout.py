"""The package's architecture, checked from its source: imports run one way.

Every import counts, lazy ones inside functions included: a lazy import is still a
dependency, only deferred. Two rules:

* no circle among modules (``graphlib`` finds one if there is), ``TYPE_CHECKING`` imports
  included;
* the layers, lowest first (a module imports only its own layer and those below):
  core -> systems -> science -> data -> store -> isolation -> render -> execution ->
  tuning -> cli, with the package's ``__init__`` and ``__main__`` on top (rendering reads
  records and cards and runs nothing; execution runs methods and writes what they give,
  the dynamics cards included, through the renderers); the built-in
  methods (``methods/``, installed as ``pidm_bench.methods``) stand beside the harness like
  any plugin and import only core, systems, science and data. Imports under
  ``TYPE_CHECKING`` are exempt from this rule alone: the method interface (core) names the
  types of the systems and the data in its annotations without importing them.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = {"pidm_bench": REPO / "pidm_bench", "pidm_bench.methods": REPO / "methods"}
LAYERS = ["core", "systems", "science", "data", "store", "isolation", "render", "execution", "tuning", "cli"]
METHODS_MAY_IMPORT = {"core", "systems", "science", "data", "methods"}


def _modules() -> dict[str, Path]:
    found = {}
    for package, folder in SOURCES.items():
        for path in folder.rglob("*.py"):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join([package, *parts])] = path
    return found


def _type_checking_nodes(tree: ast.Module) -> set[ast.AST]:
    """The import statements inside ``if TYPE_CHECKING:`` blocks."""
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING"):
            inside |= {n for stmt in node.body for n in ast.walk(stmt)}
    return inside


def _imports(module: str, path: Path, modules: dict[str, Path], *, runtime_only: bool = False) -> set[str]:
    """The package's modules that ``module`` imports (``from X import name`` counts X.name
    when that is a module, else X); with ``runtime_only``, not those under TYPE_CHECKING."""
    is_package = path.name == "__init__.py"
    targets = set()
    tree = ast.parse(path.read_text(), str(path))
    skip = _type_checking_nodes(tree) if runtime_only else set()
    for node in ast.walk(tree):
        if node in skip:
            continue
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".")[: None if is_package else -1]
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            submodules = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in modules]
            names = submodules if len(submodules) == len(node.names) else [base, *submodules]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            # a module importing its own package's __init__ runs it anyway: no edge
            if name and name != module and not module.startswith(name + "."):
                targets.add(name)
    return targets


MODULES = _modules()
GRAPH = {m: _imports(m, p, MODULES) for m, p in MODULES.items()}
RUNTIME_GRAPH = {m: _imports(m, p, MODULES, runtime_only=True) for m, p in MODULES.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_graph_sees_the_whole_package():
    # the rules below would pass on an empty graph
    assert len(GRAPH) > 100
    assert "pidm_bench.methods.enkf" in GRAPH and "pidm_bench.core.interface" in GRAPH
    assert "pidm_bench.core.interface" in GRAPH["pidm_bench.methods.enkf"]


def test_no_import_circles():
    try:
        graphlib.TopologicalSorter(GRAPH).prepare()
    except graphlib.CycleError as error:
        pytest.fail(f"import circle: {' -> '.join(error.args[1])}")


def test_layers_import_downwards_only():
    assert set(LAYERS) | {"", "__main__", "methods", "reference", "checkpoints"} >= {
        _layer(m) for m in GRAPH
    }, "a folder of the package that is in no layer"
    wrong = []
    for module, targets in RUNTIME_GRAPH.items():
        layer = _layer(module)
        for target in targets:
            other = _layer(target)
            if layer in ("", "__main__") or other == layer:
                continue
            if layer == "methods":
                allowed = other in METHODS_MAY_IMPORT
            else:
                allowed = other in LAYERS and LAYERS.index(other) < LAYERS.index(layer)
            if not allowed:
                wrong.append(f"{module} -> {target}")
    assert not wrong, "imports against the layers:\n" + "\n".join(sorted(wrong))


def test_every_module_says_its_job():
    silent = [m for m, p in MODULES.items() if not ast.get_docstring(ast.parse(p.read_text()))]
    assert not silent, f"modules without an opening docstring: {silent}"


def test_every_folder_of_modules_is_a_package():
    # setup.py finds packages by their __init__.py: a folder without one would import from
    # a checkout (as a namespace package) yet be missing from the wheel
    folders = {p.parent for folder in SOURCES.values() for p in folder.rglob("*.py")}
    missing = sorted(str(f.relative_to(REPO)) for f in folders if not (f / "__init__.py").is_file())
    assert not missing, f"folders of modules without an __init__.py: {missing}"
