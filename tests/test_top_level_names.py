"""One name, one thing: public top-level names defined in more than one module of the package.

A function, class or constant defined at the top of two modules is either one job written
twice (keep one and import it) or two things under one name (rename the less central one for
its role). The names below still repeat, each for the reason given; a new repeat fails here.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "src" / "cartpos"

ALLOWED: dict[str, str] = {
    # one interface that every module of a kind provides
    "add_parser": "every cli command module's parser hook",
    "run": "every cli command module's entry",
    "export": "cli.study's export command over study.export.export",
    "JIT_INLINE": "what jit_same inlines, declared by each module it compiles",
    "run_study": "api.run_study: the public wrapper of study.runner.run_study",
    "train": "api.train: the public wrapper of learn.single_run.train",
    # the compiled engine's numba twins and the one transition (issue 28's kernel work)
    "advance": "learn.engine.jitted's twin of core.dynamics.advance",
    "transition": "learn.engine.jitted's twin of core.dynamics.transition (jit_same)",
    "float_bits": "learn.engine.jitted's twin of core.keying.float_bits",
    "off_track": "learn.engine.jitted's twin of core.dynamics.off_track",
    "state_key": "learn.engine.jitted's twin of core.keying.state_key",
    "reward_value": "learn.engine.jitted's twin of rewards.builtin.reward_value",
    "run_body": "learn.engine.jitted's twin of rewards.program.run_body",
    "run_prologue": "learn.engine.jitted's twin of rewards.program.run_prologue",
    "shaped_reward": "learn.engine.jitted's twin of rewards.potential.shaped_reward",
    "mix64": "the retyped twins of learn (greedy, kernels, qlearning)",
    "row_argmax": "the retyped twins of learn (greedy, kernels)",
    "tie_pick": "the retyped twins of learn (greedy, kernels)",
    "score": "learn.engine.kernels and report.forensics",
    "draw": "learn.engine.pack's random draws and report.study_report's figures",
    "step": "control.optimal.dfs's compiled copy of the transition",
    "quadratic": "envs.vector_rewards' array forms of the built-in rewards",
    "sparse": "envs.vector_rewards' array forms of the built-in rewards",
    "tent": "envs.vector_rewards' array forms of the built-in rewards",
    # report.forensics (another part of the work)
    "ARRAYS": "report.forensics and study.store",
    "render": "report.forensics and report.study_report",
    "share_text": "report.forensics and report.number_format",
}
"""Public names that still repeat, with the reason (the learn/ and forensics ones are work in
progress elsewhere)."""


def top_level_names() -> dict[str, list[str]]:
    """Public top-level name -> the modules defining it (functions, classes, assignments)."""
    defs: dict[str, set[str]] = defaultdict(set)
    for path in sorted(PACKAGE.rglob("*.py")):
        if "__pycache__" in path.parts:  # generated kernels, not source
            continue
        module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names = [node.name]
            elif isinstance(node, ast.Assign):
                names = [t.id for t in node.targets if isinstance(t, ast.Name)]
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                names = [node.target.id]
            else:
                names = []
            for name in names:
                if not name.startswith("_"):
                    defs[name].add(module)
    return {n: sorted(m) for n, m in defs.items() if len(m) > 1}


def test_no_new_public_name_is_defined_in_two_modules():
    repeated = top_level_names()
    new = {n: m for n, m in repeated.items() if n not in ALLOWED}
    assert not new, f"defined in more than one module: {new}"


def test_the_scan_sees_a_known_repeat():
    """The scan itself works: a repeat that is still there is found."""
    assert top_level_names()["add_parser"][0].startswith("cartpos.cli.")
