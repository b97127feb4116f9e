"""``loopgraph sweep``: run a spec's cells (datasets x methods x parameters x seeds) on Dask.

A thin shell over ``loopgraph.eval.sweep`` (its docstring documents the spec format). The
benchmark scripts that run their grids as sweeps (``scripts/bench_robust.py``,
``scripts/bench_loops.py``) take the same way-to-run flags (``add_run_arguments``) and run
through ``run_spec``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register", "add_run_arguments", "check_run_arguments", "run_spec", "run"]


def add_run_arguments(cmd: argparse.ArgumentParser) -> None:
    """The flags that say where and how a sweep's cells run (not what they are)."""
    cmd.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:8786)"
    )
    cmd.add_argument(
        "--workers", type=int, default=None, help="local cluster's worker processes (default: cores)"
    )
    cmd.add_argument("--serial", action="store_true", help="run every cell in this process (debugging)")
    cmd.add_argument("--retry-failed", action="store_true", help="run failed and timed-out cells again")
    cmd.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_run_arguments(args: argparse.Namespace) -> None:
    """``ValueError`` (one line) for a contradictory or impossible way to run."""
    if args.serial and (args.scheduler or args.workers):
        raise ValueError("--serial runs in this process: it takes neither --scheduler nor --workers")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser("sweep", help="run a grid of cells on Dask (local cluster or --scheduler)")
    cmd.add_argument("spec", type=Path, help="sweep spec (TOML: [sweep] axes + the shared run configuration)")
    cmd.add_argument("--out", required=True, type=Path, help="sweep folder (cells done there are not rerun)")
    add_run_arguments(cmd)
    cmd.add_argument("--time-limit", type=float, default=None, help="seconds per cell (default: the spec's)")
    cmd.set_defaults(handler=run)


def run_spec(spec, out: Path, args: argparse.Namespace, time_limit: float | None = None):
    """Run or resume ``spec`` into ``out`` the way ``args`` says (``add_run_arguments``'s flags),
    with a progress bar and a summary line; the ``SweepResult``."""
    from loopgraph.eval.sweep import run_sweep
    from loopgraph.eval.sweep.runner import CellProgress

    check_run_arguments(args)
    progress: list[CellProgress] = []

    def started(total: int, pending: int) -> None:
        print(f"{total} cells, {total - pending} done before, {pending} to run", file=sys.stderr)
        if pending and not args.no_progress:
            progress.append(CellProgress(pending))

    result = run_sweep(
        spec,
        out,
        scheduler=args.scheduler,
        workers=args.workers,
        serial=args.serial,
        retry_failed=args.retry_failed,
        time_limit=time_limit,
        on_start=started,
        on_record=lambda record: progress[0](record) if progress else None,
    )
    statuses = [r["status"] for r in result.records]
    print(f"outputs: {out.resolve()}  (results.csv, report.md)")
    print(
        f"  cells {len(statuses)}: {statuses.count('ok')} ok, {statuses.count('failed')} failed, "
        f"{statuses.count('timed out')} timed out; {result.ran} run now in {result.seconds:.1f} s"
    )
    return result


def run(args: argparse.Namespace) -> int:
    """Run or resume one sweep."""
    from loopgraph.eval.sweep import read_spec

    check_run_arguments(args)
    if args.time_limit is not None and not args.time_limit > 0:
        raise ValueError(f"--time-limit must be a positive number of seconds, got {args.time_limit}")
    run_spec(read_spec(args.spec), args.out, args, args.time_limit)
    return 0
