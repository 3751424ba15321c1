"""The layers of ``src/cartpos``: a rank per package, every import pointing down, no circle.

Each package of ``src/cartpos`` is one layer; :data:`LAYERS` lists them bottom-up. A module
may import modules of its own layer or of a layer listed before it, never of one after it.
Between modules (not only packages) there is no import circle. The top level holds only the
packages plus :data:`TOP_LEVEL_MODULES`, and no two modules share a basename.

An edge ``A -> B`` means module ``A`` imports module ``B`` anywhere in its source: at module
level, inside a function, or under ``TYPE_CHECKING`` (a deferred import is a dependency all
the same). ``from P import x`` is an edge to the module ``P.x`` if there is one, else to ``P``.
Imports by name (``importlib.import_module`` tables, Gymnasium entry points) are not edges.
The graph is built from the ``ast`` of every source file, so nothing is imported to build it.
"""

from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "cartpos"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors",),              # the one exception hierarchy
    ("infra",),               # io (output sets), locks, resources, version
    ("analysis",),            # metrics, criteria, stats: pure functions over arrays
    ("core",),                # dynamics, keying, schedules, validate
    ("rewards",),             # reward specs, expressions, user functions, potentials
    ("learn",),               # TrainConfig, the reference loop, the compiled engine, rollouts
    ("envs",),                # the Gymnasium shells
    ("control",),             # controllers, LQR, the proven optimum
    ("deep",),                # SB3 agents on envs
    ("study",),               # study files, runner, store, backends
    ("report",),              # the paper's report, the study report, beyond/finer/robustness
    ("cli", "api", ""),       # the entry points: commands, notebook API, the package __init__
)
"""The layers, bottom-up. ``""`` is the package's own ``__init__`` (the public API)."""

RANK = {name: i for i, names in enumerate(LAYERS) for name in names}

TOP_LEVEL_MODULES = {"__init__.py", "api.py", "errors.py"}
"""The only modules directly in ``src/cartpos``; everything else lives in a layer package."""


def _module_name(path: Path, src: Path = SRC) -> tuple[str, bool]:
    parts = list(path.relative_to(src.parent).with_suffix("").parts)
    is_pkg = parts[-1] == "__init__"
    if is_pkg:
        parts = parts[:-1]
    return ".".join(parts), is_pkg


@lru_cache(maxsize=4)
def module_imports(src: Path = SRC) -> dict[str, set[str]]:
    """Every module of the package -> the ``cartpos`` modules it imports (absolute names)."""
    paths = sorted(src.rglob("*.py"))
    known = {_module_name(p, src)[0] for p in paths}
    out: dict[str, set[str]] = {}
    for path in paths:
        name, is_pkg = _module_name(path, src)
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
                for a in node.names:
                    sub = f"{target}.{a.name}"
                    found.add(sub if sub in known else target)
        resolved = set()
        for m in found:
            while m not in known and "." in m:  # ``import cartpos.x.name``: the module part
                m = m.rsplit(".", 1)[0]
            if m in known and m != name:
                resolved.add(m)
        out[name] = resolved
    return out


def layer_of(module: str) -> str:
    """The layer of a module: its package below ``cartpos`` (``""`` for ``cartpos`` itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def upward_imports(imports: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Every edge from a module to a module of a layer ranked above its own."""
    return sorted((a, b) for a, targets in imports.items() for b in targets
                  if RANK[layer_of(b)] > RANK[layer_of(a)])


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


def stray_top_level(src: Path = SRC) -> list[str]:
    """Entries of ``src`` that are neither a ranked layer package nor a stated top module."""
    stray = []
    for entry in sorted(src.iterdir()):
        if entry.is_dir():
            if entry.name == "__pycache__" or not any(entry.rglob("*.py")):
                continue  # not a package (what an old checkout's bytecode leaves behind)
            if not (entry / "__init__.py").is_file() or entry.name not in RANK:
                stray.append(entry.name + "/")
        elif entry.suffix == ".py" and entry.name not in TOP_LEVEL_MODULES:
            stray.append(entry.name)
    return stray


def shared_basenames(src: Path = SRC) -> dict[str, list[str]]:
    """Module basenames (``__init__`` aside) found in more than one place."""
    seen: dict[str, list[str]] = {}
    for path in sorted(src.rglob("*.py")):
        if path.stem != "__init__":
            seen.setdefault(path.stem, []).append(str(path.relative_to(src)))
    return {stem: where for stem, where in seen.items() if len(where) > 1}


def test_top_level_holds_only_the_layer_packages_and_the_stated_modules():
    assert stray_top_level() == []
    packages = {p.name for p in SRC.iterdir() if (p / "__init__.py").is_file()}
    assert packages == {name for name in RANK if name and name not in ("errors", "api")}


def test_every_module_belongs_to_a_ranked_layer():
    assert not [m for m in module_imports() if layer_of(m) not in RANK]


def test_no_import_points_to_a_layer_above():
    up = upward_imports(module_imports())
    assert up == [], "imports from a layer to one above it: " + ", ".join(
        f"{a} -> {b}" for a, b in up)


def test_no_import_circle_between_modules():
    cycle = find_cycle(module_imports())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_no_two_modules_share_a_basename():
    assert shared_basenames() == {}


def test_function_level_and_relative_imports_are_edges(tmp_path):
    pkg = tmp_path / "cartpos"
    (pkg / "core").mkdir(parents=True)
    (pkg / "report").mkdir()
    for f in ("__init__.py", "core/__init__.py", "report/__init__.py", "report/figures.py"):
        (pkg / f).write_text("")
    (pkg / "core" / "dynamics.py").write_text(
        "def f():\n    from cartpos.report import figures\n")
    (pkg / "core" / "keying.py").write_text("from .dynamics import f\nimport cartpos.errors\n")
    (pkg / "errors.py").write_text("from cartpos.core.keying import name_not_module\n")
    imports = module_imports(pkg)
    assert imports["cartpos.core.dynamics"] == {"cartpos.report.figures"}
    assert imports["cartpos.core.keying"] == {"cartpos.core.dynamics", "cartpos.errors"}
    assert upward_imports(imports) == [("cartpos.core.dynamics", "cartpos.report.figures"),
                                       ("cartpos.errors", "cartpos.core.keying")]


def test_the_checks_find_what_they_are_given(tmp_path):
    graph = {"cartpos.a": {"cartpos.b"}, "cartpos.b": {"cartpos.c"},
             "cartpos.c": {"cartpos.a"}, "cartpos.d": {"cartpos.a"}}
    assert find_cycle(graph) == ["cartpos.a", "cartpos.b", "cartpos.c", "cartpos.a"]
    assert find_cycle({"cartpos.a": {"cartpos.b"}}) is None
    # the study layer may not reach up into the report, even inside a function
    assert upward_imports({"cartpos.study.runner": {"cartpos.report.paper_study"},
                           "cartpos.report.paper_study": {"cartpos.study.runner"}}) == [
        ("cartpos.study.runner", "cartpos.report.paper_study")]
    pkg = tmp_path / "cartpos"
    (pkg / "engine").mkdir(parents=True)
    (pkg / "engine" / "__init__.py").write_text("")
    (pkg / "core" / "__pycache__").mkdir(parents=True)  # bytecode only: not a package
    for f in ("__init__.py", "api.py", "errors.py", "config.py"):
        (pkg / f).write_text("")
    assert stray_top_level(pkg) == ["config.py", "engine/"]
    (pkg / "engine" / "config.py").write_text("")
    assert shared_basenames(pkg) == {"config": ["config.py", "engine/config.py"]}


@pytest.mark.parametrize("layer", [name for names in LAYERS for name in names])
def test_every_layer_exists(layer):
    path = SRC / (f"{layer}.py" if layer in ("errors", "api") else
                  "__init__.py" if layer == "" else f"{layer}/__init__.py")
    assert path.is_file(), path
