"""No import cycle among the project's modules (packages unified_net, heads, tasks), nor
among its packages: heads, tasks and each unified_net.<subpackage> (core, io, metrics, ...).

Every module is parsed with `ast` (nothing is imported) and every import of a project module
counts, at module level or inside a function: a function-level import hides a cycle from
Python's start-up, not from the design. `from pkg import name` where pkg.name is a module
is an import of that module; an import of a package's __init__ is an import of the package.
Imports under `if TYPE_CHECKING:` never run and are left out (annotations only). Also: the
command line starts without the heavy libraries (what the function-level imports are for).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("unified_net", "heads", "tasks")


def project_modules(root: Path = REPO) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of the project's packages."""
    modules: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Every Import / ImportFrom node, anywhere, except those under `if TYPE_CHECKING:`."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        children = list(ast.iter_child_nodes(node))
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            children = node.orelse
        stack.extend(children)


def _owner(name: str, modules: dict[str, Path]) -> str | None:
    """The longest prefix of a dotted name that is a project module (None: not the project's)."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in modules:
            return candidate
    return None


def imported_modules(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules `module` imports anywhere in its file."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in _imports(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            if node.level:  # relative: from the module's package, one level up per extra dot
                package = module.split(".") if is_package else module.split(".")[:-1]
                base = ".".join(package[: len(package) - (node.level - 1)] + ([node.module] if node.module else []))
            else:
                base = node.module
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
        found.update(t for t in map(lambda t: _owner(t, modules), targets) if t is not None and t != module)
    return found


def import_graph(root: Path = REPO) -> dict[str, set[str]]:
    modules = project_modules(root)
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def package_of(module: str) -> str:
    """The package a module belongs to: heads, tasks, unified_net.<first subpackage> (unified_net
    itself and its top-level modules stand alone), as /work/shared/tools/pkg_cycles.py groups them."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "unified_net" and len(parts) > 1 else parts[0]


def package_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module graph folded onto packages: package -> the other packages its modules import."""
    packages: dict[str, set[str]] = {}
    for module, imported in graph.items():
        source = package_of(module)
        packages.setdefault(source, set()).update(p for p in map(package_of, imported) if p != source)
    return packages


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as [a, b, ..., a], or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph):
        if state.get(start):
            continue
        path = [start]
        state[start] = 1
        pending = [iter(sorted(graph[start]))]
        while pending:
            nxt = next(pending[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                pending.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                pending.append(iter(sorted(graph.get(nxt, ()))))
    return None


def test_the_graph_sees_function_level_and_submodule_imports(tmp_path):
    pkg = tmp_path / "unified_net"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("VERSION = 1\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from unified_net.b import g\n")
    (pkg / "b.py").write_text("from unified_net import a\nfrom unified_net import VERSION\nfrom . import c\n")
    (pkg / "c.py").write_text("import unified_net.sub.d\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from unified_net.a import f\n")
    (pkg / "sub" / "d.py").write_text("from .. import c\nfrom ..sub import e\n")
    (pkg / "sub" / "e.py").write_text("")
    graph = import_graph(tmp_path)
    assert graph["unified_net.a"] == {"unified_net.b"}
    assert graph["unified_net.b"] == {"unified_net.a", "unified_net", "unified_net.c"}
    assert graph["unified_net.c"] == {"unified_net.sub.d"}
    assert graph["unified_net.sub.d"] == {"unified_net.c", "unified_net.sub.e"}
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1] and len(cycle) == 3
    assert find_cycle({"x": {"y"}, "y": {"z"}, "z": set()}) is None


def test_no_import_cycle_among_the_project_modules():
    graph = import_graph()
    assert {"unified_net.runtime.infer", "unified_net.evaluation", "heads.pose", "tasks"} <= set(graph)
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_package_graph_folds_modules_onto_packages(tmp_path):
    for folder in ("unified_net/a", "unified_net/b", "heads", "tasks"):
        (tmp_path / folder).mkdir(parents=True)
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "unified_net" / "__init__.py").write_text("")
    (tmp_path / "unified_net" / "a" / "x.py").write_text("from unified_net.a import y\ndef f():\n    from unified_net.b.z import g\n")
    (tmp_path / "unified_net" / "a" / "y.py").write_text("")
    (tmp_path / "unified_net" / "b" / "z.py").write_text("import heads.h\n")
    (tmp_path / "heads" / "h.py").write_text("from unified_net import a\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import tasks\n")
    packages = package_graph(import_graph(tmp_path))
    assert packages == {"unified_net": set(), "unified_net.a": {"unified_net.b"}, "unified_net.b": {"heads"}, "heads": {"unified_net.a"}, "tasks": set()}
    cycle = find_cycle(packages)
    assert cycle is not None and len(cycle) == 4 and set(cycle) == {"unified_net.a", "unified_net.b", "heads"}


def test_no_import_cycle_among_the_packages():
    """A package imports only the packages below it (core < heads < metrics < tasks < model /
    decode, core < io < synth < data, ..., bench, cli on top), function-level imports included;
    core finds the tasks through entry points (core.registry), not by importing them."""
    packages = package_graph(import_graph())
    assert {"heads", "tasks", "unified_net.core", "unified_net.metrics", "unified_net.evaluation", "unified_net.bench", "unified_net.cli"} <= set(packages)
    cycle = find_cycle(packages)
    assert cycle is None, "package import cycle: " + " -> ".join(cycle)


HEAVY = ("torch", "onnxruntime", "onnx", "rerun", "mcap", "rosbags", "pycocotools", "faster_coco_eval")


def test_the_command_line_starts_without_the_heavy_libraries():
    """Every `unified-net` start imports all subcommand modules (for their arguments): those
    import torch, ONNX, rerun, mcap and the COCO tools only when a command runs."""
    code = f"import sys; from unified_net.cli.main import build_parser; build_parser(); print([m for m in {HEAVY!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
