"""Speed of method ``laser-bayes``: today's verification against the fast one, side by side.

Per CARMEN log (``reference+noise`` odometry, seed 0) the method runs three times, with the
configuration that reproduces the verification as it was (``TODAY``: every candidate scan, five
full ICP runs each) and with the defaults (odometry prefilter, batched starts, coarse-to-fine
screening; and whatever the leave-one-building-out protocol chose for recall), and with the
exact speed-ups only (``EXACT``: prefilter and batched starts, today's recall settings), and
reports the per-scan wall time (split into the appearance part the paper
timed and the ICP verification added here) and the loops each accepted, scored by the metric
error of their pose against the reference (*wrong pose*: > 0.5 m or 0.1 rad). The accepted
loops of each run are compared with today's pair by pair. A synthetic rebuild of the map space for 2000
scans of 361 beams (the paper's scanner) is timed too.

Every (log, variant) row is cached in ``--cache`` (JSON, written atomically) and reused on the
next call: today's runs on Freiburg 079 take about half an hour. Delete a row to re-measure it.
BLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` say otherwise.

``--versus CACHE`` adds a table of this run's rows against the rows of the same (log, variant) in
another run's cache, e.g. one made with another commit's code: CPU ms per scan of both, loops,
wrong poses, recall and the loops the two share (``versus.md``).

Usage::

    PYTHONPATH=. python scripts/bench_laser_bayes.py --out results/bench_laser_bayes \\
        --cache results/bench_laser_bayes/cache.json
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

# One BLAS thread unless told otherwise: on 2 shared cores a multi-threaded eigh of a 180 x 180
# covariance fights the other process and was measured 2-4x slower (2.9 ms against 6-13 ms).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402

DATA = data_root()
LOGS = ("intel", "aces", "csail", "freiburg-079")
# the configuration that reproduces the verification before the speed-up (same loops, verified)
# the recall-related parameters as they were before issue 20
TODAY_RECALL = {
    "accept_partners": False,
    "track_window": 0,
    "odometry_sigma_xy_quadratic": 3e-4,
    "odometry_bias_correction": False,
}
_UNSCREENED = {"icp_screen": (), "icp_fraction_screen": (), "icp_coarse_points": 0}
TODAY = {**TODAY_RECALL, "icp_prefilter": False, **_UNSCREENED}
# the exact speed-ups alone: odometry prefilter and batched starts, no screening
EXACT = {**TODAY_RECALL, **_UNSCREENED}
# the default of the second session of issue 20 (before tracking back, several tracking targets
# and tracking first)
SECOND = {
    "track_back": False,
    "track_targets": 1,
    "track_min_inliers": 0.6,
    "track_first": False,
    "icp_fraction_screen": (),
}
VARIANTS = {
    "today": TODAY,
    "exact": EXACT,
    "second": SECOND,
    "track first": {**SECOND, "track_first": True},
    "default": {},
    "2 scans": {"icp_candidates": 2},
    # the appearance search's ICP on the 5 most probable nodes, not 8: no loop it accepted on the
    # four logs and the synthetic world (seed 0) came from node rank 5, 6 or 7
    "5 nodes": {"icp_nodes": 5},
    # issue 20, fifth session: the default without its inlier screens at iterations 12, 16 and
    # 20 (the default before them; see scripts/lobo_laser_bayes.py)
    "no late screen": {"icp_fraction_screen": ()},
}


def bench_log(name: str, overrides: dict) -> dict:
    """Per-scan times and accepted loops of one method run on a CARMEN log."""
    from loopgraph.eval.loop_metrics import loop_pose_errors, loop_precision_recall, wrong_pose
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence, with_loop_truth
    from loopgraph.frontend.methods import make_method

    sequence = carmen_sequence(
        DATA / "carmen" / f"{name}-corrected.log.gz", odometry="reference+noise", seed=0
    )
    method = make_method("laser-bayes", overrides)
    cpu = time.process_time()
    for frame in sequence.frames:
        method.observe(frame)
    cpu = time.process_time() - cpu
    observe = np.asarray(method.timing["observe"]) * 1000
    verify = np.asarray(method.timing["verify"]) * 1000
    appearance = observe - verify
    rebuild = np.asarray(method.timing["pca_rebuild"]) * 1000
    loops = method.finish()
    pairs = np.asarray([(h.query, h.match) for h in loops], dtype=int).reshape(-1, 2)
    poses = np.asarray([h.T_match_query for h in loops]).reshape(-1, 3, 3)
    reference = np.asarray([f.ground_truth for f in sequence.frames])
    wrong = wrong_pose(loop_pose_errors(pairs, poses, reference))
    # the loop truth of every run (reference positions within 3 m, at least 50 scans apart)
    recall = loop_precision_recall(pairs, with_loop_truth(sequence).loop_truth)["recall"]
    return {
        "log": name,
        "scans": len(sequence),
        "beams": int(sequence.frames[0].scan.ranges.size),
        "ms_per_scan_mean": float(observe.mean()),
        "ms_per_scan_p95": float(np.percentile(observe, 95)),
        "cpu_ms_per_scan": 1000 * cpu / len(sequence),
        "ms_appearance_mean": float(appearance.mean()),
        "ms_verify_mean": float(verify.mean()),
        "ms_pca_rebuild_mean": float(rebuild.mean()),
        "ms_pca_rebuild_max": float(rebuild.max()),
        "pca_rebuilds": len(rebuild),
        "accepted": len(loops),
        "wrong_pose": int(wrong.sum()),
        "recall": recall,
        "queries": len(set(pairs[:, 0].tolist())),
        "pairs": pairs.tolist(),
        "load_average": os.getloadavg()[0],
    }


def bench_pca(frames: int = 2000, beams: int = 361, dimension: int = 40) -> dict:
    """Map space for ``frames`` random scans: incremental accumulate + rebuild vs batch SVD."""
    from loopgraph.frontend.laser.pca_space import ScanScatter, project

    rng = np.random.default_rng(0)
    scans = 5 + rng.random((frames, beams)) * 20
    acc = ScanScatter(beams)
    start = time.perf_counter()
    for s in scans:
        acc.add(s)
    accumulate = time.perf_counter() - start
    start = time.perf_counter()
    space = acc.space(dimension)
    project(scans, space)
    rebuild = time.perf_counter() - start
    start = time.perf_counter()
    for s in scans:  # one scan at a time, as the paper's per-scan projection
        project(s, space)
    one_by_one = time.perf_counter() - start
    start = time.perf_counter()
    centred = scans - scans.mean(0)
    np.linalg.svd(centred, full_matrices=False)
    batch = time.perf_counter() - start
    return {
        "frames": frames,
        "beams": beams,
        "dimension": dimension,
        "ms_accumulate_per_scan": 1000 * accumulate / frames,
        "ms_rebuild_and_reproject": 1000 * rebuild,
        "ms_project_one_scan": 1000 * one_by_one / frames,
        "ms_batch_svd": 1000 * batch,
    }


def _recall(row: dict) -> str:
    """The row's loop recall against the 3 m truth, or ``-`` where not measured."""
    return "-" if row.get("recall") is None else f"{row['recall']:.3f}"


def report(rows: dict, pca: dict, reference: str = "today") -> str:
    """Markdown table: per log, the variants side by side, their loops compared with ``reference``'s."""
    lines = [
        "| log | scans | beams | variant | appearance mean [ms] | ICP mean | total mean | total p95 "
        f"| CPU mean [ms] | loops accepted | queries | wrong pose | recall (3 m) | same loops as {reference} "
        "| load |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for log in LOGS:
        for variant in VARIANTS:
            r = rows.get(f"{log}/{variant}")
            if r is None:
                continue
            today = rows.get(f"{log}/{reference}")
            same = (
                "-"
                if variant == reference or today is None
                else (
                    "yes"
                    if sorted(map(tuple, r["pairs"])) == sorted(map(tuple, today["pairs"]))
                    else f"{len(set(map(tuple, r['pairs'])) & set(map(tuple, today['pairs'])))} shared"
                )
            )
            lines.append(
                f"| {log} | {r['scans']} | {r['beams']} | {variant} | {r['ms_appearance_mean']:.1f} | "
                f"{r['ms_verify_mean']:.1f} | {r['ms_per_scan_mean']:.1f} | {r['ms_per_scan_p95']:.1f} | "
                f"{r['cpu_ms_per_scan']:.1f} | {r['accepted']} | {r.get('queries', '-')} | "
                f"{r['wrong_pose']} | {_recall(r)} | {same} | "
                f"{r['load_average']:.1f} |"
            )
    p = pca
    lines += [
        "",
        f"PCA for {p['frames']} scans x {p['beams']} beams, lambda {p['dimension']}: accumulate "
        f"{p['ms_accumulate_per_scan']:.3f} ms/scan, rebuild + reproject "
        f"{p['ms_rebuild_and_reproject']:.1f} ms, one scan's projection {p['ms_project_one_scan']:.4f} ms, "
        f"batch SVD {p['ms_batch_svd']:.1f} ms (paper: < 10 s; projection < 20 ms/scan).",
    ]
    return "\n".join(lines) + "\n"


def versus_report(rows: dict, other: dict, label: str) -> str:
    """Markdown table: each row of ``rows`` against the row of the same key in ``other`` (``label``)."""
    lines = [
        f"| log | variant | CPU mean [ms], {label} | CPU mean [ms], this run | ratio "
        f"| loops ({label} / this) | wrong pose | recall (3 m) | loops shared | load |",
        "|---|---|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for key, r in rows.items():
        o = other.get(key)
        if o is None:
            continue
        mine, theirs = set(map(tuple, r["pairs"])), set(map(tuple, o["pairs"]))
        shared = "all (same pairs)" if mine == theirs else f"{len(mine & theirs)} of {len(theirs)}"
        lines.append(
            f"| {r['log']} | {key.split('/', 1)[1]} | {o['cpu_ms_per_scan']:.1f} | "
            f"{r['cpu_ms_per_scan']:.1f} | {r['cpu_ms_per_scan'] / o['cpu_ms_per_scan']:.2f} | "
            f"{o['accepted']} / {r['accepted']} | "
            f"{o['wrong_pose']} / {r['wrong_pose']} | {_recall(o)} / {_recall(r)} | {shared} | "
            f"{o['load_average']:.1f} / {r['load_average']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write ``bench.json`` and ``bench.md`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cache", type=Path, default=None, help="JSON of finished rows (resumable)")
    parser.add_argument("--logs", nargs="*", default=list(LOGS))
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS))
    parser.add_argument("--reference", default="today", help="the variant whose loops the others match")
    parser.add_argument("--versus", type=Path, default=None, help="another run's cache to compare rows with")
    parser.add_argument("--versus-label", default="other", help="the other run's name in the table")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    cache = args.cache or args.out / "cache.json"
    rows = json.loads(cache.read_text()) if cache.exists() else {}
    unknown = set(args.variants) - set(VARIANTS)
    if unknown:
        parser.error(f"unknown variants {sorted(unknown)}; choose from {sorted(VARIANTS)}")
    for log in args.logs:
        for variant in args.variants:
            key = f"{log}/{variant}"
            if key in rows:
                continue
            rows[key] = bench_log(log, VARIANTS[variant])
            atomic_write_text(cache, json.dumps(rows, indent=1))
            print(key, f"{rows[key]['ms_per_scan_mean']:.1f} ms/scan", flush=True)
    pca = bench_pca()
    text = report(rows, pca, args.reference)
    atomic_write_text(args.out / "bench.json", json.dumps({"rows": rows, "pca_2000": pca}, indent=1))
    atomic_write_text(args.out / "bench.md", text)
    print(text)
    if args.versus is not None:
        try:
            other = json.loads(args.versus.read_text())
        except (OSError, json.JSONDecodeError) as error:
            parser.error(f"--versus {args.versus}: not a cache of this script ({error})")
        versus = versus_report(rows, other, args.versus_label)
        atomic_write_text(args.out / "versus.md", versus)
        print(versus)
    return 0


if __name__ == "__main__":
    sys.exit(main())
