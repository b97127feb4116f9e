"""The ``loopgraph`` command line: a thin shell over the library.

Parse, load config, call library functions, map known errors to one-line messages and exit
codes (2 for bad input or usage, 1 for anything unexpected). Logging is configured here only.
Each sub-command lives in its own module under ``eval.commands``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from loopgraph.eval.commands import command_names
from loopgraph.frontend.errors import DataError

__all__ = ["main", "build_parser", "plain_text"]


def plain_text(docstring_line: str) -> str:
    """A docstring line for the terminal: RST literals (double backticks) become plain words."""
    return docstring_line.replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    from loopgraph import __version__

    parser = argparse.ArgumentParser(prog="loopgraph", description=plain_text(__doc__.splitlines()[0]))
    parser.add_argument("--version", action="version", version=f"loopgraph {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages, show tracebacks")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in command_names():
        importlib.import_module(f"loopgraph.eval.commands.{name}").register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return args.handler(args)
    except (DataError, ValueError, FileExistsError) as exc:
        if args.verbose:
            raise
        print(f"loopgraph: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("loopgraph: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
