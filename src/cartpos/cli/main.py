"""Entry point of the ``cartpos`` command.

Each subcommand lives in its own module of this package exposing ``add_parser(subparsers)``
(which sets ``func`` on its parser) and is listed in :data:`COMMANDS`.

Exit codes
----------
``0``
    Done.
``1``
    The system failed the command (an ``OSError`` such as a full disk): one line on stderr.
``2``
    Bad input, or refused before any work (:class:`~cartpos.errors.CartposError`: a bad
    argument, an output folder in use, a size that cannot fit): one line on stderr.
``130``
    Interrupted (``SIGINT``, Ctrl-C).
``143``
    Terminated (``SIGTERM``): handled like ``SIGINT``, so staged files are removed and the
    output folder keeps its previous set (128 + 15, what a shell reports for a SIGTERM).

A signal at any moment gives 130 or 143 and one line, never a traceback and never 0: see
:func:`main`, and :mod:`cartpos_entry` (the console script), which handles signals from before
the first heavy import.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import signal
import sys
import threading

from cartpos.cli.stdout import results_only
from cartpos.errors import CartposError

COMMANDS: tuple[str, ...] = ("train", "control", "optimal", "reproduce", "study")
"""Subcommand modules of :mod:`cartpos.cli`, in the order ``--help`` lists them."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line and exit 2, and whose help is plain words.

    The descriptions are the commands' module docstrings: their reST markup (double
    backquotes, ``:mod:`` roles) is removed from ``--help`` (:func:`cartpos.cli.common.plain`).
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)

    def format_help(self) -> str:
        from cartpos.cli.common import plain

        self.description = plain(self.description)
        for action in self._actions:
            for a in (action, *getattr(action, "_choices_actions", ())):
                if isinstance(a.help, str):
                    a.help = plain(a.help)
        return super().format_help()


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every subcommand of :data:`COMMANDS`."""
    import cartpos

    parser = _Parser(prog="cartpos", description=cartpos.__doc__.splitlines()[0])
    __version__ = cartpos.__version__

    parser.add_argument("--version", action="version", version=f"cartpos {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"cartpos.cli.{name}").add_parser(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """Raised in the main thread on ``SIGTERM``, so clean-up runs as for Ctrl-C."""


_CAUGHT: list[int] = []
"""The signals :func:`_on_signal` turned into exceptions during the running command."""


def _on_signal(signum, frame) -> None:
    """While a command works: record the signal, raise it as an exception (clean-up runs)."""
    _CAUGHT.append(signum)
    if signum == signal.SIGTERM:
        raise Terminated
    raise KeyboardInterrupt


_SYSTEM_WORDS = {errno.ENOSPC: "the disk is full: ", errno.EDQUOT: "the disk quota is full: ",
                 errno.EFBIG: "the file-size limit of this process (ulimit -f) is reached: "}
"""What an ``OSError`` of these codes means, in words, before its own message."""


def _run(args: argparse.Namespace) -> tuple[int, str | None]:
    """Run the parsed command; returns its exit code and the one line to print (if any)."""
    try:
        return int(args.func(args) or 0), None
    except CartposError as exc:
        return 2, f"cartpos {args.command}: error: {exc}"
    except Terminated:
        return 143, "cartpos: terminated"
    except KeyboardInterrupt:
        return 130, "cartpos: interrupted"
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        why = _SYSTEM_WORDS.get(exc.errno, "")
        return 1, f"cartpos {args.command}: error: {why}{exc.strerror or exc}{where}"


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring).

    Signals (main thread only): while the parser is built and the arguments are read (the
    commands' modules are imported then), ``SIGINT`` and ``SIGTERM`` end the process at once
    with one line (:func:`cartpos_entry.exit_now`: nothing has been written yet). While the
    command works they raise ``KeyboardInterrupt`` / :class:`Terminated`, so staged files are
    removed, and they are recorded: a signal that a library swallowed, or turned into another
    error, still ends the command with 130 / 143 and the one line, never 0. The previous
    handlers are restored on return.
    """
    from cartpos.infra.heartbeat import starting
    from cartpos.infra.wallclock import start_command
    from cartpos_entry import EXIT_CODES, WORDS, exit_now

    start_command(whole_process=argv is None)  # argv None: the process is this command

    handled = threading.current_thread() is threading.main_thread()
    previous = {s: signal.getsignal(s) for s in EXIT_CODES} if handled else {}
    try:
        if handled:
            for s in EXIT_CODES:
                signal.signal(s, exit_now)
        parser = build_parser()
        args = parser.parse_args(argv)
        _CAUGHT.clear()
        if handled:
            for s in EXIT_CODES:
                signal.signal(s, _on_signal)
        try:
            with results_only(), starting(  # a start-up heartbeat only when the process is
                    f"cartpos {args.command}: starting (imports and checks)",  # this command
                    enabled=argv is None and not getattr(args, "no_progress", False)):
                code, line = _run(args)
        except KeyboardInterrupt:  # a second signal while the first was handled
            code, line = 130, "cartpos: interrupted"
        if handled:  # from here a signal ends the process at once, with its own line
            for s in EXIT_CODES:
                signal.signal(s, exit_now)
        if _CAUGHT:
            sig = _CAUGHT[0]
            code, line = EXIT_CODES[sig], f"cartpos: {WORDS[sig]}"
        if line:
            sys.stderr.write(line + "\n")
        return code
    finally:
        for s, h in previous.items():
            if h is not None:  # None: a handler not installed from Python, left as it is
                signal.signal(s, h)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
