"""How much a revisit driven the other way can be scan-matched on the CARMEN logs (laser-bayes).

A 180 deg scanner driving a corridor the other way sees the half-plane it had behind it: the
two scans overlap only in what lies between the two positions (side walls) and beyond both.
For every revisiting scan whose loop truth (reference positions within 3 m, >= 50 scans back)
holds only scans seen with a heading more than 90 deg off ("opposite only"), this script
aligns it by ICP onto its nearest true match twice: from the reference relative pose (an
oracle start: the best any search could hope for) and from the five starting rotations the
method uses. A row counts as *alignable* when the result passes the method's fitness and
degeneracy bounds (``frontend.laser.verification.icp_fit_accepted``) with a pose within
0.5 m / 0.1 rad of the reference. Same-direction rows are measured the same way for contrast.

Usage::

    PYTHONPATH=. python scripts/measure_laser_opposite.py --out results/laser_opposite
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402

LOGS = ("intel", "aces", "csail", "freiburg-079")


def measure(name: str, limit: int) -> dict:
    """Alignable fraction of the opposite-only and same-direction revisiting scans of one log."""
    from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence, with_loop_truth
    from loopgraph.frontend.geometry import relative, se2_params
    from loopgraph.frontend.icp_multistart import icp_2d_multistart
    from loopgraph.frontend.laser.config import LaserBayesConfig
    from loopgraph.frontend.laser.verification import icp_fit_accepted
    from loopgraph.frontend.scan_geometry import scan_points
    from loopgraph.frontend.scan_matching import icp_2d_batch

    config = LaserBayesConfig()
    sequence = with_loop_truth(
        carmen_sequence(
            data_root() / "carmen" / f"{name}-corrected.log.gz", odometry="reference+noise", seed=0
        )
    )
    truth = sequence.loop_truth
    reference = np.asarray([f.ground_truth for f in sequence.frames])
    rows = np.flatnonzero(truth.any(axis=1))
    rng = np.random.default_rng(0)
    if len(rows) > limit:  # long logs: a seeded sample of the rows
        rows = np.sort(rng.choice(rows, limit, replace=False))
    counts = {k: {"rows": 0, "oracle": 0, "starts": 0} for k in ("opposite", "same")}
    for q in rows:
        matches = np.flatnonzero(truth[q])
        T_mq = relative(reference[matches], reference[q])
        turned = np.abs(se2_params(T_mq)[:, 2]) > np.pi / 2
        kind = "opposite" if turned.all() else "same"
        pool = matches if kind == "opposite" else matches[~turned]
        j = int(pool[np.argmin(np.linalg.norm(reference[pool, :2, 2] - reference[q, :2, 2], axis=1))])
        source, target = scan_points(sequence.frames[q].scan), scan_points(sequence.frames[j].scan)
        T_ref = relative(reference[j], reference[q])
        counts[kind]["rows"] += 1
        for label, res in (
            (
                "oracle",
                icp_2d_batch(source, target, T_ref[None], inlier_distance=config.icp_inlier_distance)[0],
            ),
            ("starts", icp_2d_multistart(source, target, np.radians(config.icp_start_degrees))),
        ):
            right = not wrong_pose(
                loop_pose_errors(np.array([[q, j]]), res.T_target_source[None], reference)
            )[0]
            counts[kind][label] += int(icp_fit_accepted(res, config) and right)
    return {"log": name, **counts}


def main(argv: list[str] | None = None) -> int:
    """Write ``opposite.json`` and ``opposite.md`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--logs", nargs="*", default=list(LOGS))
    parser.add_argument("--limit", type=int, default=400, help="largest number of rows per log (sampled)")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    results = [measure(name, args.limit) for name in args.logs]
    lines = [
        "| log | opposite-only rows | alignable from the reference pose | from the 5 starts "
        "| same-direction rows | alignable from the reference pose | from the 5 starts |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        o, s = r["opposite"], r["same"]
        lines.append(
            f"| {r['log']} | {o['rows']} | {o['oracle']} | {o['starts']} | {s['rows']} | {s['oracle']} | "
            f"{s['starts']} |"
        )
    atomic_write_text(args.out / "opposite.json", json.dumps(results, indent=1))
    atomic_write_text(args.out / "opposite.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
