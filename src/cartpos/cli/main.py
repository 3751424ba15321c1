"""Entry point of the ``cartpos`` command.

Each subcommand lives in its own module of this package exposing ``add_parser(subparsers)``
(which sets ``func`` on its parser) and is listed in :data:`COMMANDS`. Input errors
(:class:`~cartpos.errors.CartposError`, bad arguments) become one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from cartpos.errors import CartposError

COMMANDS: tuple[str, ...] = ("train", "control", "optimal", "reproduce", "study")
"""Subcommand modules of :mod:`cartpos.cli`, in the order ``--help`` lists them."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every available subcommand."""
    import cartpos

    parser = _Parser(prog="cartpos", description=cartpos.__doc__.splitlines()[0])
    __version__ = cartpos.__version__

    parser.add_argument("--version", action="version", version=f"cartpos {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"cartpos.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"cartpos.cli.{name}":
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CartposError as exc:
        sys.stderr.write(f"cartpos {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("cartpos: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
