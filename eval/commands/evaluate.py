"""``loopgraph evaluate EST REF``: ATE, RPE and KITTI drift of one estimate against a reference.

The figures equal evo's (``evo_ape`` / ``evo_rpe`` with the same alignment, delta and
association settings). TUM and EuRoC files are associated by time stamp; KITTI files by index
(they must have the same number of poses) unless both have a times file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from loopgraph.eval.config_io import json_text

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser(
        "evaluate", help="ATE / RPE / drift of an estimated trajectory against a reference"
    )
    cmd.add_argument("est", type=Path, help="estimated trajectory file")
    cmd.add_argument("ref", type=Path, help="reference (ground-truth) trajectory file")
    cmd.add_argument(
        "--format",
        default=None,
        choices=("tum", "kitti", "euroc"),
        help="file format of the estimate (default: told from the file, as 'loopgraph info' does)",
    )
    cmd.add_argument(
        "--ref-format", default=None, choices=("tum", "kitti", "euroc"), help="reference format, if other"
    )
    cmd.add_argument(
        "--align", default="se3", choices=("se3", "sim3", "se2", "origin", "scale", "none"), help="alignment"
    )
    cmd.add_argument("--n-to-align", type=int, default=None, help="fit the alignment on the first N poses")
    cmd.add_argument("--max-diff", type=float, default=0.01, help="association tolerance [s]")
    cmd.add_argument("--offset", type=float, default=0.0, help="time offset added to the estimate [s]")
    cmd.add_argument("--delta", type=float, default=1.0, help="RPE spacing (frames or metres)")
    cmd.add_argument("--delta-unit", default="frames", choices=("frames", "m"), help="RPE spacing unit")
    cmd.add_argument("--all-pairs", action="store_true", help="RPE over all (overlapping) pairs")
    cmd.add_argument("--est-times", type=Path, default=None, help="KITTI times file of the estimate")
    cmd.add_argument("--ref-times", type=Path, default=None, help="KITTI times file of the reference")
    cmd.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    cmd.set_defaults(handler=run)


def _table(result: dict) -> str:
    rows = [
        ("ATE [m]", result["ate"]),
        ("RPE trans [m]", result["rpe"]),
        ("RPE rot [deg]", result["rpe_rotation_deg"]),
    ]
    keys = ("rmse", "mean", "median", "std", "min", "max")
    lines = [f"{'':16s}" + "".join(f"{k:>12s}" for k in keys)]
    lines += [f"{name:16s}" + "".join(f"{stats[k]:12.6f}" for k in keys) for name, stats in rows]
    drift = result["kitti_drift"]
    if drift["segments"]:
        lines.append(
            f"KITTI drift: t_err {drift['t_err_percent']:.4f} %, "
            f"r_err {drift['r_err_deg_per_100m']:.4f} deg/100 m "
            f"({drift['segments']} segments)"
        )
    lines.append(f"poses: {result['poses']}, alignment: {result['align']}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Print the figures of one estimate against one reference."""
    from loopgraph.eval.api import evaluate

    result = evaluate(
        args.est,
        args.ref,
        format=args.format,
        ref_format=args.ref_format,
        est_times=args.est_times,
        ref_times=args.ref_times,
        max_diff=args.max_diff,
        offset=args.offset,
        align=args.align,
        n_to_align=args.n_to_align,
        delta=args.delta,
        delta_unit=args.delta_unit,
        all_pairs=args.all_pairs,
    )
    if args.json:
        print(json_text(result), end="")
    else:
        print(_table(result))
    return 0
