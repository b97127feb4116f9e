"""One module per ``loopgraph`` sub-command, found by listing this package.

Each module has ``register(subparsers)``, which adds its parser and sets ``handler`` to the
function that runs it (``handler(args) -> exit code``). ``ORDER`` puts the main commands first
in ``--help``; any other module here follows alphabetically.
"""

from __future__ import annotations

import argparse
import pkgutil

__all__ = ["command_names", "add_method_argument"]

ORDER = ("simulate", "process", "view")


def command_names() -> list[str]:
    """Names of the sub-command modules, in help order."""
    found = sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_"))
    return [n for n in ORDER if n in found] + [n for n in found if n not in ORDER]


def add_method_argument(parser: argparse.ArgumentParser) -> None:
    """``--method``, the same for every command that runs a loop-closure method."""
    from loopgraph.frontend.methods import FUSION_SEPARATOR, REGISTRY

    def method_name(text: str) -> str:
        unknown = [part for part in text.split(FUSION_SEPARATOR) if part not in REGISTRY]
        if unknown:
            raise argparse.ArgumentTypeError(
                f"unknown method {', '.join(map(repr, unknown))}; choose from {', '.join(sorted(REGISTRY))}, "
                f"or several joined by {FUSION_SEPARATOR!r}"
            )
        return text

    parser.add_argument(
        "--method",
        default=None,
        type=method_name,
        metavar="METHOD",
        help=f"loop-closure method: {', '.join(sorted(REGISTRY))}, or several joined by "
        f"{FUSION_SEPARATOR!r} to fuse them (e.g. appearance+laser-bayes); default: appearance on "
        "images, laser-bayes on scans",
    )
