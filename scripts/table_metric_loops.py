"""Before / after table of ``loopgraph process`` runs: ATE, loop quality and the kept loops' pose errors.

Usage: ``python scripts/table_metric_loops.py RUN [RUN ...]`` with run folders written by
``loopgraph process synthetic --method M --seed N --out RUN``; prints one markdown row per run.

Pose errors are those of the loops the back end kept (``loops.csv``, ``accepted = 1``) against the
reference poses (``trajectory_ground_truth.tum``), by ``eval.loop_metrics.loop_pose_errors``;
``wrong pose`` is the run's ``loop_wrong_pose`` (error above 0.5 m or 0.1 rad). NEES: the kept
loops' normalised squared error ``e^T Omega e`` with their own information matrix, median and the
share above the 3-dof 99 % gate 11.34 (a right covariance: median 2.37, 1 % above).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

HEADER = (
    "| run | ATE odometry [m] | ATE optimised [m] | ratio | loop precision | loop recall | kept / proposed | "
    "wrong pose | kept-loop translation error, median / p90 / max [m] | heading error, median / p90 [deg] | "
    "NEES median / over gate |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def kept_pose_errors(run: Path) -> tuple[np.ndarray, np.ndarray]:
    """Translation [m] and heading [rad] errors (K, 2) and NEES (K,) of the kept loops of a run folder."""
    from loopgraph.eval.loop_metrics import loop_pose_errors
    from loopgraph.eval.trajectory_io import read_tum
    from loopgraph.frontend.geometry import relative, se2, se2_log, se3_to_se2

    reference = se3_to_se2(read_tum(run / "trajectory_ground_truth.tum").poses)
    rows = [r for r in csv.DictReader((run / "loops.csv").read_text().splitlines()) if r["accepted"] == "1"]
    if not rows:
        return np.zeros((0, 2)), np.zeros(0)
    pairs = np.array([(int(r["query"]), int(r["match"])) for r in rows])
    fields = np.array([[float(v) for v in r["measurement"].split()] for r in rows])  # x y theta, info
    T = se2(*fields[:, :3].T)
    upper = fields[:, 3:9]  # g2o: the upper triangle of the information matrix, row by row
    information = upper[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
    e = se2_log(relative(relative(reference[pairs[:, 1]], reference[pairs[:, 0]]), T))
    nees = np.einsum("ki,kij,kj->k", e, information, e)
    return loop_pose_errors(pairs, T, reference), nees


def row(run: Path) -> str:
    m = json.loads((run / "metrics.json").read_text())
    err, nees = kept_pose_errors(run)
    t, h = err[:, 0], np.degrees(err[:, 1])
    ate = f"{m['ate_rmse_odometry']:.3f} | {m['ate_rmse_optimized']:.3f} | {m['ate_ratio']:.3f}"
    loops = (
        f"{m['loop_precision']:.3f} | {m['loop_recall']:.3f} | {m['loops_accepted']} / {m['loops_proposed']}"
    )
    return (
        f"| {run.name} | {ate} | {loops} | "
        f"{m['loop_wrong_pose']} | {np.median(t):.3f} / {np.percentile(t, 90):.3f} / {t.max():.3f} | "
        f"{np.median(h):.2f} / {np.percentile(h, 90):.2f} | "
        f"{np.median(nees):.2f} / {np.mean(nees > 11.34):.3f} |"
    )


if __name__ == "__main__":
    print(HEADER)
    for folder in sys.argv[1:]:
        print(row(Path(folder)))
