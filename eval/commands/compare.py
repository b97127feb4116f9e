"""``loopgraph compare DIR [DIR ...]``: the before/after-closure report of one or several runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser("compare", help="before/after-closure report (report.md + PNGs) of runs")
    cmd.add_argument("runs", nargs="+", type=Path, help="run folders written by 'process'")
    cmd.add_argument("--out", type=Path, default=None, help="report folder (default: DIR/report for one run)")
    cmd.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="ground-truth TUM file (default: trajectory_ground_truth.tum in each run folder)",
    )
    cmd.add_argument(
        "--loo", type=int, default=None, help="leave-one-out at most this many loops (default 30)"
    )
    cmd.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Write the report; print its path and any worse-than-odometry warning."""
    from loopgraph.eval.report import LEAVE_ONE_OUT_MAX, write_report

    if args.out is None:
        if len(args.runs) > 1:
            raise ValueError("several runs need --out")
        args.out = args.runs[0] / "report"
    limit = LEAVE_ONE_OUT_MAX if args.loo is None else args.loo
    path, reports = write_report(args.runs, args.out, args.reference, limit)
    for r in reports:
        if r.worse_than_odometry:
            print(f"WARNING: optimization made {r.run.name} worse than odometry", file=sys.stderr)
    print(f"report: {path.resolve()}")
    return 0
