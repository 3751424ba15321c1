"""A command's results alone on stdout: file descriptor 1 goes to stderr for the command.

Stdout holds a command's results (with ``--json`` / ``--jsonl`` one parseable document), and
nothing else: :func:`cartpos.cli.main.main` runs every command inside :func:`results_only`.
User code (a reward module, at import or at every call) may write to file descriptor 1
directly (``os.write(1, ...)``, a C library's ``printf``, numba's ``print``,
``sys.__stdout__``), which replacing ``sys.stdout`` alone does not catch. :func:`results_only`
moves descriptor 1 to stderr for the block and gives ``sys.stdout`` a stream of its own on the
real stdout, so only what cartpos writes through ``sys.stdout`` reaches it.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from collections.abc import Iterator


def _fileno(stream) -> int | None:
    try:
        return stream.fileno()
    except (AttributeError, OSError, ValueError):
        return None


@contextlib.contextmanager
def results_only() -> Iterator[None]:
    """For the block: fd 1 is stderr, and ``sys.stdout`` writes to the real stdout.

    Where ``sys.stdout`` is not file descriptor 1 (a test's capture) it is left as it is and
    only the descriptor moves. Nothing changes when there is no descriptor 1 to move.
    """
    with contextlib.suppress(OSError, ValueError, AttributeError):
        sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    old = sys.stdout
    mine = None
    try:
        if _fileno(old) == 1:
            mine = io.TextIOWrapper(io.FileIO(saved, "w", closefd=False),
                                    encoding=getattr(old, "encoding", None) or "utf-8",
                                    errors=getattr(old, "errors", None) or "strict",
                                    line_buffering=getattr(old, "line_buffering", False))
            sys.stdout = mine
        os.dup2(2, 1)
        yield
    finally:
        try:
            if mine is not None:
                with contextlib.suppress(OSError, ValueError):
                    mine.flush()
                if sys.stdout is mine:
                    sys.stdout = old
        finally:
            with contextlib.suppress(OSError):
                os.dup2(saved, 1)
            os.close(saved)
