"""``loopgraph info PATH [--json]``: what a dataset holds (kind, frames, sensors, counts)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from loopgraph.eval.config_io import json_text

__all__ = ["format_description", "register", "run"]

_UNITS = {"duration": "s", "path_length": "m", "ground_truth_path_length": "m"}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    info = subparsers.add_parser("info", help="say what a dataset holds (kind, frames, sensors, loops)")
    info.add_argument(
        "path",
        help="'synthetic', a dataset or image folder, the Lip6 root, a CARMEN log, a .mat loop matrix, "
        "a g2o graph, or a TUM / KITTI trajectory",
    )
    info.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    info.set_defaults(handler=run)


def format_description(description: dict[str, Any]) -> str:
    """A human-readable table of a ``describe`` result: one ``key  value [unit]`` line per entry."""
    lines = []
    for key, value in description.items():
        if isinstance(value, float):
            text = f"{value:.3f}"
        elif isinstance(value, list):
            text = ", ".join(str(v) for v in value)
        elif isinstance(value, dict):
            text = "; ".join(
                f"{name}: " + ", ".join(f"{k} {v}" for k, v in entry.items()) if isinstance(entry, dict)
                else f"{name}: {entry}"
                for name, entry in value.items()
            )
        else:
            text = str(value)
        unit = _UNITS.get(key)
        lines.append(f"{key:<26} {text}" + (f" {unit}" if unit else ""))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Describe one dataset on standard output."""
    from loopgraph.eval.dataset_info import describe
    from loopgraph.frontend.datasets.inspect import DatasetProblems

    try:
        description = describe(args.path)
    except DatasetProblems as error:
        print(f"loopgraph: error: {error.path}: {len(error.problems)} problem(s)", file=sys.stderr)
        for problem in error.problems:
            print(f"  {problem}", file=sys.stderr)
        return 2
    if args.json:
        print(json_text(description, indent=None, sort_keys=False), end="")
    else:
        print(format_description(description))
    return 0
