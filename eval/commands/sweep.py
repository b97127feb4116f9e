"""``loopgraph sweep``: run a spec's cells (datasets x methods x parameters x seeds) on Dask.

A thin shell over ``loopgraph.eval.sweep`` (its docstring documents the spec format).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser("sweep", help="run a grid of cells on Dask (local cluster or --scheduler)")
    cmd.add_argument("spec", type=Path, help="sweep spec (TOML: [sweep] axes + the shared run configuration)")
    cmd.add_argument("--out", required=True, type=Path, help="sweep folder (cells done there are not rerun)")
    cmd.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:8786)"
    )
    cmd.add_argument(
        "--workers", type=int, default=None, help="local cluster's worker processes (default: cores)"
    )
    cmd.add_argument("--serial", action="store_true", help="run every cell in this process (debugging)")
    cmd.add_argument("--time-limit", type=float, default=None, help="seconds per cell (default: the spec's)")
    cmd.add_argument("--retry-failed", action="store_true", help="run failed and timed-out cells again")
    cmd.add_argument("--no-progress", action="store_true", help="no progress bar")
    cmd.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run or resume one sweep."""
    from loopgraph.eval.sweep import expand_cells, read_spec, run_sweep
    from loopgraph.eval.sweep.runner import CellProgress, pending_cells

    if args.serial and (args.scheduler or args.workers):
        raise ValueError("--serial runs in this process: it takes neither --scheduler nor --workers")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.time_limit is not None and not args.time_limit > 0:
        raise ValueError(f"--time-limit must be a positive number of seconds, got {args.time_limit}")
    spec = read_spec(args.spec)
    cells = expand_cells(spec)
    pending = len(pending_cells(cells, args.out / "cells", args.retry_failed))
    print(f"{len(cells)} cells, {len(cells) - pending} done before, {pending} to run", file=sys.stderr)
    result = run_sweep(
        spec,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        serial=args.serial,
        retry_failed=args.retry_failed,
        time_limit=args.time_limit,
        on_record=None if args.no_progress or not pending else CellProgress(pending),
    )
    statuses = [r["status"] for r in result.records]
    print(f"outputs: {args.out.resolve()}  (results.csv, report.md)")
    print(
        f"  cells {len(statuses)}: {statuses.count('ok')} ok, {statuses.count('failed')} failed, "
        f"{statuses.count('timed out')} timed out; {result.ran} run now in {result.seconds:.1f} s"
    )
    return 0
