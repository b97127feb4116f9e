"""``loopgraph evaluate EST REF``: ATE, RPE and KITTI drift of one estimate against a reference.

The figures equal evo's (``evo_ape`` / ``evo_rpe`` with the same alignment, delta and
association settings). TUM and EuRoC files are associated by time stamp; KITTI files by index
(they must have the same number of poses) unless both have a times file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["register", "run", "evaluate_pair"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    cmd = subparsers.add_parser(
        "evaluate", help="ATE / RPE / drift of an estimated trajectory against a reference"
    )
    cmd.add_argument("est", type=Path, help="estimated trajectory file")
    cmd.add_argument("ref", type=Path, help="reference (ground-truth) trajectory file")
    cmd.add_argument("--format", default="tum", choices=("tum", "kitti", "euroc"), help="file format of both")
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


def evaluate_pair(est, ref, *, align="se3", n_to_align=None, delta=1.0, delta_unit="frames", all_pairs=False):
    """Every figure of one associated pair of trajectories, as a plain dict.

    Parameters
    ----------
    est, ref : Trajectory
        Associated estimate and reference (equal length N).
    align, n_to_align : see ``eval.alignment.align``.
    delta, delta_unit, all_pairs : see ``eval.metrics.rpe_pairs``.

    Returns
    -------
    dict
        ``ate`` [m], ``rpe`` (translation, [m]), ``rpe_rotation_deg`` [deg]: each a dict of
        rmse, mean, median, std, min, max; ``kitti_drift`` (see ``eval.kitti_drift``)
        computed on the aligned estimate; ``poses`` (N).
    """
    from loopgraph.eval import alignment, metrics
    from loopgraph.eval.kitti_drift import kitti_drift

    if delta_unit == "frames":
        delta = int(delta)
    options = {
        "delta": delta,
        "delta_unit": delta_unit,
        "all_pairs": all_pairs,
        "align": align,
        "n_to_align": n_to_align,
    }
    moved = alignment.align(est, ref, align, n_to_align)
    drift = kitti_drift(moved, ref)
    drift["per_length"] = {str(int(k)): v for k, v in drift["per_length"].items()}
    return {
        "poses": len(est),
        "align": align,
        "ate": metrics.ate(est, ref, align, n_to_align).as_dict(),
        "rpe": metrics.rpe(est, ref, "translation", **options).as_dict(),
        "rpe_rotation_deg": metrics.rpe(est, ref, "rotation_deg", **options).as_dict(),
        "rpe_delta": delta,
        "rpe_delta_unit": delta_unit,
        "kitti_drift": drift,
    }


def _load(args: argparse.Namespace):
    from loopgraph.eval import association
    from loopgraph.eval.trajectory_io import read_trajectory

    ref_format = args.ref_format or args.format
    est = read_trajectory(args.est, args.format, args.est_times)
    ref = read_trajectory(args.ref, ref_format, args.ref_times)
    by_index = (
        args.format == "kitti"
        and ref_format == "kitti"
        and (args.est_times is None or args.ref_times is None)
    )
    if by_index:
        if len(est) != len(ref):
            raise ValueError(
                "KITTI files without times files are matched by index but have "
                f"{len(est)} and {len(ref)} poses"
            )
        return est, ref
    return association.associate(est, ref, max_diff=args.max_diff, offset=args.offset)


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
    est, ref = _load(args)
    result = evaluate_pair(
        est,
        ref,
        align=args.align,
        n_to_align=args.n_to_align,
        delta=args.delta,
        delta_unit=args.delta_unit,
        all_pairs=args.all_pairs,
    )
    if args.json:
        print(json.dumps(result, indent=2, sort_keys=True, allow_nan=True))
    else:
        print(_table(result))
    return 0
