"""``loopgraph detect``: the loop-closure method alone on a sequence, scored against ground truth.

A thin shell over ``loopgraph.detect`` (see ``eval.detect`` for the ground truth it finds and
the files it writes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from loopgraph.eval.commands import add_method_argument


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""

    cmd = subparsers.add_parser("detect", help="loop detection alone, scored against loop ground truth")
    cmd.add_argument(
        "dataset",
        nargs="?",
        default=None,
        help="Lip6 Outdoor folder, an image folder, a 'simulate' folder, 'synthetic' or a CARMEN log "
        "(default: the --config file's dataset)",
    )
    add_method_argument(cmd)
    cmd.add_argument("--out", required=True, type=Path, help="output folder (must be empty or new)")
    cmd.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    cmd.add_argument(
        "--config", type=Path, default=None, help="run configuration ([dataset] [method] [detect])"
    )
    cmd.add_argument("--truth", type=Path, default=None, help="ground truth: .mat loop matrix or pair list")
    cmd.add_argument("--tolerance", type=int, default=None, help="± frames a match may be off (default 0)")
    cmd.add_argument(
        "--min-gap", type=int, default=None, help="ignore matches at most this many frames back (default 0)"
    )
    cmd.add_argument("--seed", type=int, default=None, help="dataset seed (synthetic world, odometry noise)")
    cmd.add_argument("--frames", type=int, default=None, help="synthetic world frames")
    cmd.add_argument("--no-progress", action="store_true", help="no progress bar")
    cmd.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Detect loops in one sequence into an output folder."""
    from loopgraph.eval.api import detect
    from loopgraph.eval.progress import ProgressBar

    options = {key: getattr(args, key) for key in ("seed", "frames") if getattr(args, key) is not None}
    result = detect(
        args.dataset,
        method=args.method,
        config=args.config,
        dataset_options=options,
        truth=args.truth,
        tolerance=args.tolerance,
        min_gap=args.min_gap,
        out=args.out,
        overwrite=args.overwrite,
        observers=[] if args.no_progress else [ProgressBar(None)],
    )
    m = result.metrics
    print(f"outputs: {result.out.resolve()}")
    print(f"  {'frames':26s} {m['frames']}")
    print(f"  {'ms_per_frame_mean':26s} {m['ms_per_frame_mean']:.2f}  (p95 {m['ms_per_frame_p95']:.2f})")
    if "recall_at_100_precision" in m:
        for key in (
            "recall_at_100_precision",
            "pr_auc",
            "average_precision",
            "accept_precision",
            "accept_recall",
        ):
            print(f"  {key:26s} {m[key]:.4f}")
        print(f"  {'truth':26s} {m['truth']} (±{m['tolerance_frames']} frames, gap > {m['min_gap_frames']})")
    else:
        print("  no ground truth: pass --truth FILE to score")
    return 0
