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
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading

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


def _on_sigterm(signum, frame) -> None:
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Turn ``SIGTERM`` into :class:`Terminated` for the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with _sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except CartposError as exc:
        sys.stderr.write(f"cartpos {args.command}: error: {exc}\n")
        return 2
    except Terminated:
        sys.stderr.write("cartpos: terminated\n")
        return 143
    except KeyboardInterrupt:
        sys.stderr.write("cartpos: interrupted\n")
        return 130
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        sys.stderr.write(f"cartpos {args.command}: error: {exc.strerror or exc}{where}\n")
        return 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
