"""The package's import structure: no import cycles, and the camera package without the simulator.

The import graph is read statically (``ast``) from ``src/fusionmot``. Its edges:

* every ``import`` statement counts, also those inside functions (a lazy import is still a
  dependency, and a cycle hidden by one is still a cycle), except those under
  ``if TYPE_CHECKING:``, which never run;
* ``import a.b`` is an edge to ``a.b``; relative imports are resolved;
* ``from m import n`` is an edge to the module ``m.n`` where that is a module, else to
  ``m``; and also to the package ``m`` itself unless ``m`` is a package that contains the
  importing module (Python has begun importing it already);
* the implicit import of a module's parent packages is not an edge.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import fusionmot

SRC = Path(fusionmot.__file__).resolve().parent


def _modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package)."""
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree``, except those under ``if TYPE_CHECKING:``."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (see the module docstring)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, (path, is_pkg) in mods.items():
        package = name if is_pkg else name.rpartition(".")[0]
        for node in _imports(ast.parse(path.read_text(), str(path))):
            targets: set[str] = set()
            if isinstance(node, ast.Import):
                targets = {alias.name for alias in node.names}
            else:
                if node.level:
                    base_parts = package.split(".")
                    base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                    base = ".".join(base_parts + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    if sub in mods:
                        targets.add(sub)
                        if not (name == base or name.startswith(base + ".")):
                            targets.add(base)
                    else:
                        targets.add(base)
            graph[name] |= {t for t in targets if t in mods and t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle ``[a, b, ..., a]``, or ``None`` when the graph is acyclic."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def dfs(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state:
                found = dfs(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = dfs(start)
            if found:
                return found
    return None


def test_the_cycle_finder_finds_a_cycle_and_the_graph_reads_relative_and_lazy_imports() -> None:
    """The checker itself: a known cycle is found, and the edges it reads are there."""
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    graph = import_graph()
    # relative, module level: the detector uses the refiner
    assert "fusionmot.camera.refine" in graph["fusionmot.camera.detector"]
    # inside a function: the KITTI reader's Velodyne files go through lidar.io
    assert "fusionmot.lidar.io" in graph["fusionmot.datasets.kitti"]
    # "from .. import TrackerConfig" inside a function of the demo: the package itself
    assert "fusionmot" in graph["fusionmot.apps.demo"]


def test_the_package_has_no_import_cycles() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_no_camera_module_imports_the_simulator() -> None:
    graph = import_graph()
    bad = sorted(
        (m, t) for m, ts in graph.items() if m.startswith("fusionmot.camera")
        for t in ts if t == "fusionmot.sim" or t.startswith("fusionmot.sim.")
    )  # fmt: skip
    assert not bad, f"camera modules importing the simulator: {bad}"


def test_importing_the_camera_package_loads_no_simulator_module() -> None:
    """In a fresh interpreter: ``import fusionmot.camera`` and every camera submodule."""
    code = (
        "import importlib, pkgutil, sys\n"
        "import fusionmot.camera as c\n"
        "print(sorted(m for m in sys.modules if m.startswith('fusionmot.sim')))\n"
        "for info in pkgutil.iter_modules(c.__path__):\n"
        "    importlib.import_module('fusionmot.camera.' + info.name)\n"
        "print(sorted(m for m in sys.modules if m.startswith('fusionmot.sim')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split("\n")  # fmt: skip
    assert out[0] == "[]", f"import fusionmot.camera loaded {out[0]}"
    assert out[1] == "[]", f"the camera submodules loaded {out[1]}"
