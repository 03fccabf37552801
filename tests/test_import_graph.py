"""The package structure: no import cycle between autoctl's packages (lazy imports included).

Every ``import`` statement in ``src/autoctl`` is read from the syntax tree, wherever it stands (at
module level, inside a function, under ``if TYPE_CHECKING``), so an import hidden in a function
body to break a cycle at run time still counts here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "autoctl"


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """``(imported module, line, relative)`` for every import statement in ``path``."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno, False) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
                names = [f"{target}.{a.name}" for a in node.names] if not node.module else [target]
                out += [(name, node.lineno, True) for name in names]
            else:
                out.append((node.module, node.lineno, False))
    return out


def _package(module: str) -> str:
    """The first-level part of autoctl a module belongs to (``autoctl.report.writer`` -> ``report``)."""
    parts = module.split(".")
    if len(parts) == 1:
        return "autoctl"
    candidate = SRC / parts[1]
    return parts[1] if candidate.is_dir() else parts[1].removesuffix(".py")


def package_graph() -> nx.DiGraph:
    graph = nx.DiGraph()
    for path in sorted(SRC.rglob("*.py")):
        source = _package(_module_name(path))
        graph.add_node(source)
        for target, line, _ in _imports(path):
            if target == "autoctl" or target.startswith("autoctl."):
                dest = _package(target)
                if dest != source:
                    graph.add_edge(source, dest, where=f"{path.relative_to(SRC)}:{line}")
    return graph


def _cycles(graph: nx.DiGraph) -> list[str]:
    """Each cycle of ``graph`` as ``a -> b -> a  (where each edge is imported)``."""
    return [" -> ".join(c + [c[0]]) + "  (" + ", ".join(graph.edges[a, b]["where"] for a, b in zip(c, c[1:] + c[:1]))
            + ")" for c in nx.simple_cycles(graph)]


def test_no_cycle_between_packages():
    cycles = _cycles(package_graph())
    assert not cycles, "package import cycles:\n" + "\n".join(cycles)


def test_the_layers_point_down():
    graph = package_graph()
    # What everything below the design builds on never reaches up to it.
    for low in ("errors", "plant", "controller", "simulation", "analysis", "evidence", "strategies", "tuning"):
        for high in ("generation", "orchestration", "report", "cli", "backends"):
            assert not nx.has_path(graph, low, high), f"{low} reaches {high}: {nx.shortest_path(graph, low, high)}"
    assert not nx.has_path(graph, "report", "orchestration")
    assert not nx.has_path(graph, "generation", "orchestration")
    # Exports are built from the plant, the controller law and the evidence, never from a design run.
    for high in ("generation", "orchestration", "report", "cli", "backends", "tuning", "strategies"):
        assert not nx.has_path(graph, "export", high), f"export reaches {high}: {nx.shortest_path(graph, 'export', high)}"


def test_imports_inside_the_package_are_relative():
    absolute = [f"{path.relative_to(SRC)}:{line} imports {target}"
                for path in sorted(SRC.rglob("*.py")) for target, line, relative in _imports(path)
                if not relative and target.startswith("autoctl.")]
    # The sandbox worker, its fork server and the load probe's child run as scripts in a child process;
    # everything else imports relatively (a plain ``import autoctl`` to locate the installed package is
    # not a dependency).
    absolute = [a for a in absolute if not a.startswith(("generation/_sandbox_worker.py", "generation/_sandbox_server.py",
                                                         "plant/_load_probe_child.py"))]
    assert not absolute, "\n".join(absolute)


@pytest.mark.parametrize("path", sorted((SRC / "orchestration").glob("*.py")), ids=lambda p: p.name)
def test_no_function_in_orchestration_is_over_80_lines(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    long = [(node.name, node.end_lineno - node.lineno + 1) for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 80]
    assert not long, long


#: The most lines a module of the package may have (issue 15: "no module over ~500 lines"): past it,
#: a module holds more than one idea; split it by concept, as bo.py / result.py and
#: context.py / closed_loop_tools.py are.
MAX_MODULE_LINES = 500


def test_no_module_is_over_500_lines():
    long = {str(path.relative_to(SRC)): n for path in sorted(SRC.rglob("*.py"))
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long, long


def module_graph() -> nx.DiGraph:
    """Module -> module edges (``from .x import name`` resolves to the module ``x``), lazy imports included."""
    modules = {_module_name(path) for path in SRC.rglob("*.py")}
    graph = nx.DiGraph()
    for path in sorted(SRC.rglob("*.py")):
        source = _module_name(path)
        graph.add_node(source)
        for target, line, _ in _imports(path):
            if not target.startswith("autoctl."):
                continue
            while target not in modules and "." in target:
                target = target.rsplit(".", 1)[0]
            # A module's own package (its __init__) is where it is imported from, not a dependency.
            if target != source and not source.startswith(target + "."):
                graph.add_edge(source, target, where=f"{path.relative_to(SRC)}:{line}")
    return graph


def test_no_cycle_between_modules():
    """Within a package too (campaign/adapter.py <-> campaign/spec.py was one, through a lazy import)."""
    cycles = _cycles(module_graph())
    assert not cycles, "module import cycles:\n" + "\n".join(cycles)


def test_control_laws_are_the_bottom_of_the_controller():
    """controller/laws imports nothing of autoctl but errors: the engine, the spec, the analyses and the
    export build on it, so a law never reaches a plant, a simulation or an analysis."""
    graph = module_graph()
    laws = [m for m in graph if m == "autoctl.controller.laws" or m.startswith("autoctl.controller.laws.")]
    assert laws, "controller/laws is missing"
    for module in laws:
        for target in graph.successors(module):
            assert target.startswith("autoctl.controller.laws") or target == "autoctl.errors", (
                f"{module} imports {target} ({graph.edges[module, target]['where']})")
    users = {"autoctl.controller.pi", "autoctl.controller.spec", "autoctl.analysis.robustness",
             "autoctl.analysis.loop_targets", "autoctl.analysis.loop_design", "autoctl.analysis.loop_stability"}
    for module in users:
        assert any(t.startswith("autoctl.controller.laws") for t in graph.successors(module)), (
            f"{module} no longer takes its control law from controller/laws")
