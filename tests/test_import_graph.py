"""The import graph between the packages and top-level modules of ``src/cartpos`` has no circle.

Nodes are ``cartpos.<name>``: a subpackage (``cartpos.study``, ``cartpos.report``,
``cartpos.learn.engine``, ...) or a top-level module (``cartpos.learn.train_config``,
``cartpos.envs.env``, ...). An edge ``A -> B`` means a module of ``A`` imports a module of ``B``
anywhere in its source (a function-level import counts: it is a dependency all the same). The graph
is built from the ``ast`` of every source file, so nothing is imported to build it.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "cartpos"

ALLOWED: dict[tuple[str, str], str] = {}
"""Imports allowed to close a circle, each with the step that would remove it: none now (the
list only shrinks; a new entry needs a reason and a plan)."""


def _module_name(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    is_pkg = parts[-1] == "__init__"
    if is_pkg:
        parts = parts[:-1]
    return ".".join(parts), is_pkg


def module_imports() -> dict[str, set[str]]:
    """Every module of the package -> the ``cartpos`` modules it imports (absolute names)."""
    out: dict[str, set[str]] = {}
    for path in sorted(SRC.rglob("*.py")):
        name, is_pkg = _module_name(path)
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_pkg else name.split(".")[:-1]
                    base = base[:len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                found.add(target)
                found.update(f"{target}.{a.name}" for a in node.names)  # submodules
        out[name] = {m for m in found if m.startswith("cartpos.")}
    return out


def node_of(module: str) -> str:
    """The graph node of a module: ``cartpos.<first part>``."""
    return ".".join(module.split(".")[:2])


def package_graph(imports: dict[str, set[str]],
                  allowed=ALLOWED) -> dict[str, set[str]]:
    """Edges between nodes, leaving out imports of :data:`ALLOWED` and of ``cartpos`` itself."""
    known = set(imports)
    graph: dict[str, set[str]] = {}
    for mod, targets in imports.items():
        src = node_of(mod)
        if src == "cartpos":
            continue  # the package's own __init__ re-exports the public API
        for t in targets:
            if t not in known:  # ``from cartpos.x import name``: a name, not a module
                continue
            dst = node_of(t)
            if dst == src or dst == "cartpos" or (mod, t) in allowed:
                continue
            graph.setdefault(src, set()).add(dst)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of ``graph`` as a node list (first node repeated at the end), or ``None``."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(v: str) -> list[str] | None:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == 1:
                return [*stack[stack.index(w):], w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        stack.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return None


def test_no_import_circle_between_packages():
    cycle = find_cycle(package_graph(module_imports()))
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_study_does_not_import_the_paper_report_to_train():
    imports = module_imports()
    for mod in ("cartpos.study.runner", "cartpos.study.ray_backend", "cartpos.study.store",
                "cartpos.study.measure", "cartpos.study.spec"):
        assert not {t for t in imports[mod] if node_of(t) == "cartpos.report"}, mod


def test_every_allowed_edge_still_exists():
    """An allow-list entry whose import is gone must be deleted (the list only shrinks)."""
    imports = module_imports()
    stale = [edge for edge in ALLOWED if edge[1] not in imports.get(edge[0], set())]
    assert not stale, f"remove from ALLOWED: {stale}"


def test_the_graph_finds_a_circle_it_is_given():
    graph = {"cartpos.a": {"cartpos.b"}, "cartpos.b": {"cartpos.c"},
             "cartpos.c": {"cartpos.a"}, "cartpos.d": {"cartpos.a"}}
    assert find_cycle(graph) == ["cartpos.a", "cartpos.b", "cartpos.c", "cartpos.a"]
    assert find_cycle({"cartpos.a": {"cartpos.b"}}) is None
    fake = {"cartpos.study.runner": {"cartpos.report.runs"},
            "cartpos.report.runs": {"cartpos.study.spec"}, "cartpos.study.spec": set()}
    assert find_cycle(package_graph(fake, allowed={})) == [
        "cartpos.report", "cartpos.study", "cartpos.report"]
