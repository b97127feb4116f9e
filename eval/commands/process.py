"""``loopgraph process``: detect loops, optimise, derive the topological map, write outputs.

A thin shell over ``loopgraph.process``: the options on the command line go on top of the
``--config`` file's (which alone names the dataset when no DATASET is given).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from loopgraph.eval.commands import add_method_argument


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    from loopgraph.backend.config import BATCH_DEFAULT, ROBUST_OPTIONS

    proc = subparsers.add_parser("process", help="detect loops, optimise, build the topological map")
    proc.add_argument(
        "dataset",
        nargs="?",
        default=None,
        help="'synthetic', a dataset folder written by 'simulate', or a CARMEN .log[.gz] "
        "(default: the --config file's dataset, else synthetic)",
    )
    add_method_argument(proc)
    proc.add_argument(
        "--robust",
        default=None,
        choices=ROBUST_OPTIONS,
        metavar="ROBUST",
        help=f"robust back-end option: {', '.join(ROBUST_OPTIONS)} (default {BATCH_DEFAULT})",
    )
    proc.add_argument("--out", required=True, type=Path, help="output folder (must be empty or new)")
    proc.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    proc.add_argument("--save", type=Path, default=None, help="also write a rerun recording (.rrd)")
    proc.add_argument(
        "--config", type=Path, default=None, help="run configuration (a run's config.toml reproduces it)"
    )
    proc.add_argument("--seed", type=int, default=None, help="dataset seed (synthetic world, odometry noise)")
    proc.add_argument("--frames", type=int, default=None, help="synthetic world frames")
    proc.add_argument(
        "--odometry", default=None, help="CARMEN odometry: log, log-increments or reference+noise"
    )
    proc.add_argument("--no-progress", action="store_true", help="no progress bar")
    proc.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Process one dataset into an output folder."""
    from loopgraph.eval.api import as_run_config, process
    from loopgraph.eval.progress import ProgressBar
    from loopgraph.eval.run_config import with_overrides

    options = {
        key: getattr(args, key) for key in ("seed", "frames", "odometry") if getattr(args, key) is not None
    }
    # the configuration is resolved here once, so that the progress bar knows the frame count
    config = with_overrides(
        as_run_config(args.config),
        dataset=args.dataset,
        method=args.method,
        robust=args.robust,
        dataset_options=options,
    )
    observers = [] if args.no_progress else [ProgressBar(None)]
    result = process(
        config=config, out=args.out, overwrite=args.overwrite, recording=args.save, observers=observers
    )
    _print_summary(result.out, result.metrics, result.recording)
    return 0


def _print_summary(out: Path, metrics: dict, recording: Path | None) -> None:
    print(f"outputs: {out.resolve()}")
    for key in ("frames", "loops_proposed", "loops_accepted", "places", "seconds"):
        print(f"  {key:22s} {metrics[key]}")
    for key in ("ate_rmse_odometry", "ate_rmse_optimized", "ate_ratio", "loop_precision", "loop_recall"):
        if key in metrics:
            value = metrics[key]
            print(f"  {key:22s} {'n/a (no loop accepted)' if value is None else f'{value:.4f}'}")
    for warning in metrics.get("warnings", ()):
        print(f"loopgraph: warning: {warning}", file=sys.stderr)
    if recording is not None:
        print(f"recording: {recording.resolve()}  (open with: loopgraph view {recording})")
