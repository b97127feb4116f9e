"""Print the iBoW-LCD reference row on Lip6 Outdoor against the Angeli et al. ground truth.

iBoW-LCD's published per-frame output (``lip6_outdoor/ibow_lcd_loops.txt``) is scored by its
RANSAC inliers; each frame's claimed match is its island's best frame. It goes through the same
scorer and convention as our methods (``loopgraph.eval.loop_metrics``): every query with a loop
counts, a frame iBoW-LCD did not verify scores 0, matches at most ``--min-gap`` frames back are
ignored. Rows: with and without iBoW-LCD's temporal-consistency gate (``min_consecutive_loops`` = 5
of its config; a frame failing it counts as unverified), for each ±tolerance in frames on the
match. Usage::

    python scripts/ibow_reference.py [--data DIR] [--tolerance 0 1 2 5 10] [--min-gap 40] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from loopgraph.eval.ibow_lcd import ibow_lcd_scores, read_ibow_lcd
from loopgraph.eval.loop_metrics import evaluate_loops
from loopgraph.frontend.datasets.data_root import data_root
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix

MIN_CONSECUTIVE = 5
MIN_INLIERS = 85
MIN_GAP = 40


def reference_rows(data: Path, tolerances: list[int], min_gap: int | None = MIN_GAP) -> list[dict]:
    """One dict per (gate, tolerance): recall at 100 % precision, its inlier threshold, AUC ..."""
    truth = read_loop_matrix(data / "lip6_outdoor" / "groundtruth_angeli2008.mat")
    output = read_ibow_lcd(data / "lip6_outdoor" / "ibow_lcd_loops.txt")
    rows = []
    for gate in (None, MIN_CONSECUTIVE):
        pairs = ibow_lcd_scores(output, gate)
        for tol in tolerances:
            result = evaluate_loops(*pairs, truth, tol, min_gap)
            outcome = result.outcomes(MIN_INLIERS)
            rows.append(
                {
                    "temporal_gate": gate,
                    "frames_unverified": int((pairs[2] == 0).sum()),
                    **result.summary(),
                    "precision_at_85_inliers": float(
                        (outcome == "TP").sum() / max((outcome == "TP").sum() + (outcome == "FP").sum(), 1)
                    ),
                    "recall_at_85_inliers": float((outcome == "TP").sum() / result.queries_with_loops),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--tolerance", type=int, nargs="+", default=[0, 1, 2, 5, 10])
    parser.add_argument(
        "--min-gap", type=int, default=MIN_GAP, help="ignore matches this many frames back or less"
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = reference_rows(data_root(args.data), args.tolerance, args.min_gap)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        f"iBoW-LCD on Lip6 Outdoor vs groundtruth_angeli2008.mat ({rows[0]['queries_with_loops']} query "
        f"frames with a loop, matches > {args.min_gap} frames back); score = inliers, 0 when unverified"
    )
    print(
        f"{'gate':>6s} {'tol':>4s} {'unver':>6s} {'R@100%P':>8s} {'thr':>6s} {'AUC':>6s} {'AP':>6s} "
        f"{'P@85':>6s} {'R@85':>6s}"
    )
    for r in rows:
        gate = "none" if r["temporal_gate"] is None else f">{r['temporal_gate']}"
        print(
            f"{gate:>6s} {r['tolerance_frames']:>4d} {r['frames_unverified']:>6d} "
            f"{r['recall_at_100_precision']:8.4f} "
            f"{r['threshold_at_100_precision']:6.0f} {r['auc']:6.4f} {r['average_precision']:6.4f} "
            f"{r['precision_at_85_inliers']:6.4f} {r['recall_at_85_inliers']:6.4f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
