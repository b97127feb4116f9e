"""Why do revisiting scans get no kept loop with method ``laser-bayes``? (issue 20, fourth session)

For each log (``reference+noise``, seed 0, the default back end) every *truth query* (a scan
with a reference position within 3 m of a scan at least 50 scans before it) that has no true
loop kept by the back end is put in the first class it fits:

- ``dropped by back end``: the front end proposed a true loop for it;
- ``proposed, not true``: the front end proposed a loop for it, none within the 3 m truth;
- ``cycle / sequence``: an ICP alignment passed the fitness bounds and the odometry gate, but
  the sequence check (cycle with another match) rejected it;
- ``odometry gate``: an alignment passed the fitness bounds, none the odometry gate;
- ``ICP fitness (tracked)`` / ``ICP fitness (appearance, ...)``: ICP ran on it (from the
  tracking's prediction / from the appearance search, split by whether one of the scans tried
  is a true match), nothing passed the fitness bounds;
- ``never tried, next to a loop``: no ICP run, but a scan within ``track_window`` of it has a
  kept loop; ``never tried``: the rest.

For the ``ICP fitness`` and ``never tried`` scans the script also measures the ceiling of the
tracking: ICP from the *reference* relative pose onto the nearest true match that was mapped,
against the scan alone and against its local submap (``frontend.laser.local_submap``, the odometry
of ``--submap-scans`` scans either side), counting alignments that pass the fitness bounds
(``track_min_inliers``) with a correct pose (within 0.5 m / 0.1 rad of the reference).

Usage::

    PYTHONPATH=. python scripts/diagnose_laser_recall.py --out DIR [--logs aces ...] [--method JSON]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections import Counter
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from loopgraph.backend.pipeline import BackendConfig, run_pipeline  # noqa: E402
from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402
from loopgraph.frontend.geometry import relative  # noqa: E402
from loopgraph.frontend.laser import alignment  # noqa: E402
from loopgraph.frontend.laser.local_submap import merge_scans, submap_slots  # noqa: E402
from loopgraph.frontend.laser.verification import icp_fit_accepted  # noqa: E402
from loopgraph.frontend.methods.laser_bayes import LaserBayesMethod  # noqa: E402
from loopgraph.frontend.scan_geometry import line_normals, scan_points  # noqa: E402
from loopgraph.frontend.scan_matching import icp_2d_batch  # noqa: E402

LOGS = ("aces", "csail", "intel", "freiburg-079")
CLASSES = (
    "dropped by back end",
    "proposed, not true",
    "cycle / sequence",
    "odometry gate",
    "ICP fitness (tracked)",
    "ICP fitness (appearance, a true target)",
    "ICP fitness (appearance, no true target)",
    "never tried, next to a loop",
    "never tried",
)


class RecordingMethod(LaserBayesMethod):
    """``laser-bayes`` that remembers, per query slot, how its ICP attempts fared."""

    def reset(self) -> None:
        super().reset()
        # query slot -> list of (kind, target slot, fitness passed, odometry passed)
        self.attempts: dict[int, list[tuple[str, int, bool, bool]]] = {}
        self._kind = "appearance"

    def _tracked_match(self, slot_query, n_mapped, anchor, direction):
        self._kind = "tracked"
        try:
            return super()._tracked_match(slot_query, n_mapped, anchor, direction)
        finally:
            self._kind = "appearance"

    def observe(self, frame):
        # every alignment the method judges passes through laser.alignment.best_alignment
        original = alignment.best_alignment

        def recording(config, odometry, slot_query, attempts, min_inliers=None):
            seen = []

            def recorded():
                for slot, res in attempts:
                    fit = icp_fit_accepted(res, config, min_inliers)
                    odo = fit and not odometry.chi2(slot_query, slot, res.T_target_source) > odometry.gate
                    seen.append((self._kind, int(slot), fit, bool(odo)))
                    yield slot, res

            best = original(config, odometry, slot_query, recorded(), min_inliers)
            self.attempts.setdefault(slot_query, []).extend(seen)
            return best

        alignment.best_alignment = recording
        try:
            return super().observe(frame)
        finally:
            alignment.best_alignment = original


def classify(method: RecordingMethod, sequence, run, window: int) -> tuple[dict[int, str], list[int]]:
    """Class of every truth query without a kept true loop (frame index -> class), and the kept ones."""
    truth = np.asarray(sequence.loop_truth)
    has = np.flatnonzero(truth.any(axis=1))
    kept = run.accepted_loops()
    kept_true = {int(q) for q, m in kept if truth[q, m]}
    proposed = [(h.query, h.match) for h in run.hypotheses]
    proposed_true = {q for q, m in proposed if truth[q, m]}
    proposed_any = {q for q, _ in proposed}
    kept_any = np.asarray(sorted({int(q) for q, _ in kept}), dtype=int)
    slot_of = {int(f): s for s, f in enumerate(method.frame_indices)}
    out = {}
    for q in (int(q) for q in has if q not in kept_true):
        tries = method.attempts.get(slot_of.get(q, -1), [])
        if q in proposed_true:
            out[q] = CLASSES[0]
        elif q in proposed_any:
            out[q] = CLASSES[1]
        elif any(odo for *_, odo in tries):
            out[q] = CLASSES[2]
        elif any(fit for _, _, fit, _ in tries):
            out[q] = CLASSES[3]
        elif any(kind == "tracked" for kind, *_ in tries):
            out[q] = CLASSES[4]
        elif tries:
            true_target = any(truth[q, method.frame_indices[slot]] for _, slot, _, _ in tries)
            out[q] = CLASSES[5] if true_target else CLASSES[6]
        elif len(kept_any) and np.min(np.abs(kept_any - q)) <= window:
            out[q] = CLASSES[7]
        else:
            out[q] = CLASSES[8]
    return out, sorted(kept_true)


def ceiling(method: RecordingMethod, sequence, queries: list[int], submap_scans: int) -> dict:
    """ICP from the reference pose onto the nearest mapped true match: scan alone vs local submap."""
    c = method.config
    truth = np.asarray(sequence.loop_truth)
    reference = np.asarray([f.ground_truth for f in sequence.frames])
    poses = method.odometry.poses
    counts = Counter()
    for q in queries:
        matches = np.flatnonzero(truth[q, : max(0, q - c.exclusion_window)])
        if len(matches) == 0:
            counts["no mapped true match"] += 1
            continue
        d = np.linalg.norm(reference[matches, :2, 2] - reference[q, :2, 2], axis=1)
        m = int(matches[np.argmin(d)])
        T_true = relative(reference[m], reference[q])
        src = scan_points(sequence.frames[q].scan)
        n_mapped = int(np.searchsorted(method.frame_indices, q - c.exclusion_window, "right"))
        counts["queries"] += 1
        for label, slots in (("scan", (m,)), ("submap", submap_slots(m, submap_scans, n_mapped, poses))):
            target = merge_scans(slots, m, lambda k: scan_points(sequence.frames[k].scan), poses)
            tree = cKDTree(target)
            res = icp_2d_batch(
                src,
                target,
                T_true[None],
                inlier_distance=c.icp_inlier_distance,
                target_tree=tree,
                target_normals=line_normals(target, tree),
            )[0]
            fit = icp_fit_accepted(res, c, c.track_min_inliers)
            err = loop_pose_errors(np.array([[q, m]]), res.T_target_source[None], reference)
            ok = fit and not wrong_pose(err)[0]
            counts[f"{label} passes, correct"] += int(ok)
            counts[f"{label} passes, wrong"] += int(fit and not ok)
            counts[f"{label} inliers >= 0.5"] += int(res.inlier_fraction >= 0.5)
    return dict(counts)


def diagnose(log: str, method_options: dict, submap_scans: int) -> dict:
    """Classes and ceilings of one log."""
    logging.disable(logging.WARNING)
    sequence, _ = load_sequence(
        data_root() / "carmen" / f"{log}-corrected.log.gz", {"odometry": "reference+noise", "seed": 0}
    )
    method = RecordingMethod(RecordingMethod.Config(**method_options))
    run = run_pipeline(sequence, method, BackendConfig())
    classes, kept = classify(method, sequence, run, method.config.track_window)
    counts = Counter(classes.values())
    n = len(classes) + len(kept)
    fitness = [q for q, k in classes.items() if k.startswith("ICP fitness") or k.startswith("never tried")]
    return {
        "log": log,
        "truth_queries": n,
        "kept": len(kept),
        "recall": len(kept) / n if n else None,
        "classes": {k: counts.get(k, 0) for k in CLASSES},
        "ceiling": ceiling(method, sequence, fitness, submap_scans),
    }


def report(rows: list[dict], command: str) -> str:
    """Markdown table of the classes and the ceilings."""
    lines = [
        f"`{command}`",
        "",
        "| log | truth queries | kept (recall) | " + " | ".join(CLASSES) + " |",
        "|---|---:|---:|" + "---:|" * len(CLASSES),
    ]
    for r in rows:
        lines.append(
            f"| {r['log']} | {r['truth_queries']} | {r['kept']} ({r['recall']:.3f}) | "
            + " | ".join(str(r["classes"][k]) for k in CLASSES)
            + " |"
        )
    keys = sorted({k for r in rows for k in r["ceiling"]})
    lines += ["", "| log | " + " | ".join(keys) + " |", "|---|" + "---:|" * len(keys)]
    for r in rows:
        lines.append(f"| {r['log']} | " + " | ".join(str(r["ceiling"].get(k, 0)) for k in keys) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Diagnose every log asked, write ``report.md`` and ``rows.json`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--logs", nargs="*", default=list(LOGS))
    parser.add_argument("--method", default="{}", help="laser-bayes options as JSON")
    parser.add_argument("--submap-scans", type=int, default=2)
    args = parser.parse_args(argv)
    try:
        options = json.loads(args.method)
    except json.JSONDecodeError as exc:
        parser.error(f"--method is not JSON: {exc}")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for log in args.logs:
        rows.append(diagnose(log, options, args.submap_scans))
        print(json.dumps(rows[-1]), flush=True)
        atomic_write_text(args.out / "rows.json", json.dumps(rows, indent=1))
    command = "PYTHONPATH=. python scripts/diagnose_laser_recall.py " + " ".join(argv or sys.argv[1:])
    atomic_write_text(args.out / "report.md", report(rows, command))
    print(report(rows, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
