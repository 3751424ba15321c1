"""The ``cartpos`` command's entry point: signal handling before any heavy import.

The console script ``cartpos`` calls :func:`main` here, not :func:`cartpos.cli.main.main`
directly, because importing ``cartpos`` (numpy, numba, gymnasium, ...) takes a second or more,
and a Ctrl-C in that time would otherwise print a ``KeyboardInterrupt`` traceback (or be
swallowed by a library's ``except`` and let the command run on). This module imports only
the standard library's ``os``, ``signal`` and ``sys`` (loaded with the interpreter), installs
:func:`exit_now` for ``SIGINT`` and ``SIGTERM``, and only then imports the command line.

Until a command's work starts, and again once the command has returned, a signal ends the
process at once with one line on stderr and exit code 130 (``SIGINT``) or 143 (``SIGTERM``):
nothing has been written then, or all of it has (stdout is flushed first). While the command
works, :mod:`cartpos.cli.main` raises ``KeyboardInterrupt`` instead, so clean-up runs.

What cannot be caught: a signal during the interpreter's own start-up, before this module
runs (Python's ``site`` import: the process dies by the signal, or Python prints "Fatal Python
error: init_import_site"), and ``SIGKILL``.
"""

from __future__ import annotations

import os
import signal
import sys

EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Exit code for each handled signal (128 + its number, what a shell reports)."""

WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}
"""The one line's word for each handled signal."""

_EXIT = os._exit
"""``os._exit`` as loaded (user code runs with ``os._exit`` replaced: see
:mod:`cartpos.rewards.user`; a signal must still end the process then)."""


def exit_now(signum: int, frame=None) -> None:
    """Signal handler: one line on stderr, then end the process with 128 + ``signum``."""
    try:
        os.write(2, f"cartpos: {WORDS.get(signum, 'interrupted')}\n".encode())
    finally:
        _EXIT(EXIT_CODES.get(signum, 128 + signum))


def install_exit_now() -> dict[int, object]:
    """Make ``SIGINT`` and ``SIGTERM`` call :func:`exit_now`; return the previous handlers."""
    return {s: signal.signal(s, exit_now) for s in EXIT_CODES}


def main(argv: list[str] | None = None) -> int:
    """Run the ``cartpos`` command line with signals handled from the first instant."""
    install_exit_now()
    from cartpos.cli.main import main as run  # the heavy imports: a signal exits at once

    code = run(argv)
    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        pass
    return code
