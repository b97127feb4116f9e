"""The odometry gate of ``laser-bayes`` on true relative poses: how many correct loops each form rejects.

For every log and noise seed, every pair of scans within 3 m by the reference poses and at
least 50 scans apart (up to ``--pairs`` of them, drawn with a fixed seed) is taken with its
*reference* relative pose as the match, the pose a perfect ICP would return, and tested by the
gate of ``verification.odometry_chi2`` in three forms: the linear sigma alone, the linear plus
the quadratic sigma (``odometry_sigma_xy_quadratic`` = 3e-4, the default before the bias
correction), and the linear sigma after the heading-bias correction (the default). Reported:
the share of true pairs each rejects, and the translation residual per metre driven, raw and
bias-corrected. No ICP runs: this isolates the gate from the matcher.

Usage::

    PYTHONPATH=. python scripts/measure_laser_gates.py --out DIR [--cases aces/0 aces/3 synthetic/1 ...]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import chi2

from loopgraph.frontend.atomic import atomic_write_text
from loopgraph.frontend.datasets import load_sequence
from loopgraph.frontend.datasets.data_root import data_root
from loopgraph.frontend.geometry import relative, wrap_angle
from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.verification import heading_bias_levers, heading_bias_moments, odometry_chi2

CASES = (
    *(f"aces/{s}" for s in range(5)),
    "intel/0",
    "intel/3",
    "csail/0",
    "csail/3",
    "freiburg-079/0",
    *(f"synthetic/{s}" for s in range(3)),
)
FORMS = {
    "linear": LaserBayesConfig(odometry_sigma_xy_quadratic=0.0, odometry_bias_correction=False),
    "quadratic": LaserBayesConfig(odometry_sigma_xy_quadratic=3e-4, odometry_bias_correction=False),
    "bias-corrected": LaserBayesConfig(odometry_sigma_xy_quadratic=0.0, odometry_bias_correction=True),
}


def measure(case: str, pairs: int) -> dict:
    """Rejection shares and residuals per metre of one ``log/seed``."""
    log, seed = case.split("/")
    if log == "synthetic":
        sequence, _ = load_sequence("synthetic", {"seed": int(seed)})
    else:
        path = data_root() / "carmen" / f"{log}-corrected.log.gz"
        sequence, _ = load_sequence(path, {"odometry": "reference+noise", "seed": int(seed)})
    odo = np.asarray([f.odometry for f in sequence.frames])
    ref = np.asarray([f.ground_truth for f in sequence.frames])
    path, moments = [0.0], [np.zeros((2, 2))]
    for k in range(1, len(odo)):
        step = odo[k][:2, 2] - odo[k - 1][:2, 2]
        length = float(np.linalg.norm(step))
        moments.append(heading_bias_moments(moments[-1], path[-1], step, length))
        path.append(path[-1] + length)
    close = np.asarray(sorted(cKDTree(ref[:, :2, 2]).query_pairs(3.0)), dtype=int).reshape(-1, 2)
    close = close[close[:, 1] - close[:, 0] >= 50]
    matches, queries = close[:, 0], close[:, 1]
    chosen = np.random.default_rng(0).choice(len(queries), min(pairs, len(queries)), replace=False)
    gate = float(chi2.ppf(0.99, 3))
    rejected = {name: 0 for name in FORMS}
    raw, corrected = [], []
    for q, m in zip(queries[chosen], matches[chosen], strict=True):
        L = path[q] - path[m]
        T_true = relative(ref[m], ref[q])
        levers = heading_bias_levers(odo[m], odo[q], path[m], moments[m], moments[q])
        for name, config in FORMS.items():
            rejected[name] += odometry_chi2(odo[q], odo[m], L, T_true, config, levers) > gate
        T_odo = relative(odo[m], odo[q])
        heading = np.arctan2(T_odo[1, 0], T_odo[0, 0]) - np.arctan2(T_true[1, 0], T_true[0, 0])
        bias = float(wrap_angle(heading)) / L
        fixed = T_odo[:2, 2] - bias * levers[0] - 0.5 * bias**2 * levers[1]
        raw.append(np.linalg.norm(T_odo[:2, 2] - T_true[:2, 2]) / L)
        corrected.append(np.linalg.norm(fixed - T_true[:2, 2]) / L)
    return {
        "case": case,
        "pairs": len(chosen),
        "rejected": {k: v / max(len(chosen), 1) for k, v in rejected.items()},
        "raw_per_metre_p99": float(np.percentile(raw, 99)),
        "raw_per_metre_max": float(np.max(raw)),
        "corrected_per_metre_p99": float(np.percentile(corrected, 99)),
        "corrected_per_metre_max": float(np.max(corrected)),
    }


def report(rows: list[dict]) -> str:
    """Markdown table of the rows."""
    lines = [
        "| log / seed | true pairs | rejected: linear | quadratic | bias-corrected | residual per metre: "
        "raw p99 / max | bias-corrected p99 / max |",
        "|---|---:|---:|---:|---:|---|---|",
    ]
    for r in rows:
        j = r["rejected"]
        lines.append(
            f"| {r['case']} | {r['pairs']} | {j['linear']:.3f} | {j['quadratic']:.3f} | "
            f"{j['bias-corrected']:.3f} | {r['raw_per_metre_p99']:.3f} / {r['raw_per_metre_max']:.3f} | "
            f"{r['corrected_per_metre_p99']:.3f} / {r['corrected_per_metre_max']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write ``gates.json`` and ``gates.md`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    parser.add_argument("--pairs", type=int, default=3000)
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for case in args.cases:
        rows.append(measure(case, args.pairs))
        print(json.dumps(rows[-1]), flush=True)
    atomic_write_text(args.out / "gates.json", json.dumps(rows, indent=1))
    atomic_write_text(args.out / "gates.md", report(rows))
    print(report(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
