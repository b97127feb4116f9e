"""Speed of method ``laser-bayes``: time per scan and PCA rebuild time, against the paper's figures.

The paper (Matlab, one 2 GHz Pentium IV): under 20 ms to project a scan, under 10 s to compute
the PCA for 2000 scans. Measured here: the method's own per-scan wall time on each CARMEN log,
split into the appearance part (segmentation, projection, submap models, inference: what the
paper timed) and the ICP verification this project adds, the PCA rebuild
time inside those runs, and a synthetic rebuild of the map space for 2000 scans of 361 beams
(the paper's scanner), both as the exact incremental rebuild this method uses and as a batch
SVD over the stored scans (what the paper's cost grows like).

BLAS runs on one thread unless ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` say otherwise.

Usage::

    PYTHONPATH=. python scripts/bench_laser_bayes.py --out results/bench_laser_bayes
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

from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402

DATA = data_root()


def bench_log(name: str) -> dict:
    """Per-scan and PCA rebuild times of one full run on a CARMEN log."""
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence
    from loopgraph.frontend.methods import make_method

    sequence = carmen_sequence(
        DATA / "carmen" / f"{name}-corrected.log.gz", odometry="reference+noise", seed=0
    )
    method = make_method("laser-bayes")
    for frame in sequence.frames:
        method.observe(frame)
    observe = np.asarray(method.timing["observe"]) * 1000
    verify = np.asarray(method.timing["verify"]) * 1000
    appearance = observe - verify
    rebuild = np.asarray(method.timing["pca_rebuild"]) * 1000
    return {
        "log": name,
        "scans": len(sequence),
        "beams": int(sequence.frames[0].scan.ranges.size),
        "ms_per_scan_mean": float(observe.mean()),
        "ms_per_scan_p95": float(np.percentile(observe, 95)),
        "ms_appearance_mean": float(appearance.mean()),
        "ms_appearance_p95": float(np.percentile(appearance, 95)),
        "ms_verify_mean": float(verify.mean()),
        "ms_pca_rebuild_mean": float(rebuild.mean()),
        "ms_pca_rebuild_max": float(rebuild.max()),
        "pca_rebuilds": len(rebuild),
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


def main(argv: list[str] | None = None) -> int:
    """Write ``bench.json`` and ``bench.md`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--logs", nargs="*", default=["intel", "aces", "csail"])
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    result = {
        "pca_2000": bench_pca(),
        "logs": [bench_log(name) for name in args.logs],
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg(),
    }
    (args.out / "bench.json").write_text(json.dumps(result, indent=1))
    p = result["pca_2000"]
    lines = [
        "# laser-bayes speed",
        "",
        f"Load average during the run: {result['load_average'][0]:.1f} on {os.cpu_count()} cores; "
        f"BLAS threads: {os.environ.get('OPENBLAS_NUM_THREADS')}.",
        "",
        "Per scan [ms]: *appearance* is segmentation, projection, submap models and the Bayes",
        "update (what the paper's < 20 ms covers); *ICP* is the metric verification added here.",
        "",
        "| log | scans | beams | appearance mean | appearance p95 | ICP mean | total mean | total p95 "
        "| PCA rebuild mean | max | rebuilds |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["logs"]:
        lines.append(
            f"| {r['log']} | {r['scans']} | {r['beams']} | {r['ms_appearance_mean']:.1f} | "
            f"{r['ms_appearance_p95']:.1f} | {r['ms_verify_mean']:.1f} | {r['ms_per_scan_mean']:.1f} | "
            f"{r['ms_per_scan_p95']:.1f} | {r['ms_pca_rebuild_mean']:.1f} | {r['ms_pca_rebuild_max']:.1f} | "
            f"{r['pca_rebuilds']} |"
        )
    lines += [
        "",
        f"PCA for {p['frames']} scans x {p['beams']} beams, lambda {p['dimension']}: accumulate "
        f"{p['ms_accumulate_per_scan']:.3f} ms/scan, rebuild + reproject "
        f"{p['ms_rebuild_and_reproject']:.1f} ms, one scan's projection {p['ms_project_one_scan']:.4f} ms, "
        f"batch SVD {p['ms_batch_svd']:.1f} ms (paper: < 10 s; projection < 20 ms/scan).",
    ]
    (args.out / "bench.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
