"""Helpers of the hostile suite (``tests/test_hostile_*.py``): run a command, check the refusal.

Every refused case asserts three things: exit code 2 with one line on stderr that matches the
expected message (no traceback, nothing on stdout), and what is left on disk: the files named
(a store, a study file) byte for byte as they were, and no new file in the working folder
(SQLite's ``-wal`` / ``-shm`` companions of a store a reader opened aside).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from cartpos.cli.main import main

TINY_TOML = """\
name = "tiny"
seeds = "0:3"
[base]
samples = 2
rounds = 2
steps = 5
[[arm]]
name = "R1"
reward = "quadratic"
[[arm]]
name = "R3"
reward = "sparse"
[measure]
eval_carts = [[-1.01, 10.0]]
"""
"""A study small enough that a run of it takes a fraction of a second (reference engine)."""


def listing(folder: Path) -> set[str]:
    """Every path below ``folder`` except SQLite's journal companions."""
    out = set()
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            if name.endswith(("-wal", "-shm")):
                continue
            out.add(os.path.relpath(os.path.join(root, name), folder))
    return out


def snapshot(paths) -> dict[Path, bytes | None]:
    """The bytes of each path (``None`` if it does not exist)."""
    out = {}
    for p in paths:
        p = Path(p)
        out[p] = p.read_bytes() if p.is_file() else None
    return out


def refused(argv: list[str], match: str, capsys, folder: Path, keep=(), code: int = 2) -> str:
    """Run ``cartpos argv`` in-process and check it is refused cleanly; returns stderr.

    ``keep`` names files that must be left byte for byte as they were; ``code`` is the exit
    code (2: refused input; 1 only where the system failed midway, such as a full disk).
    """
    before_files = listing(folder)
    before = snapshot(keep)
    got = main(argv)
    out, err = capsys.readouterr()
    assert got == code, (argv, got, err)
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err, err
    assert out == "", out
    assert re.search(match, err), (match, err)
    assert snapshot(keep) == before, f"{argv} changed {list(keep)}"
    assert listing(folder) == before_files, \
        f"{argv} left {sorted(listing(folder) ^ before_files)}"
    return err
