"""Two versions of ``icp_multistart.icp_2d_multistart`` side by side: CPU time and identical results.

The other version is a file that defines ``icp_2d_multistart``: ``frontend/scan_matching.py`` of a
commit before ``icp_multistart`` was split off (it was defined there), e.g.
``git show ea99f16:frontend/scan_matching.py > /tmp/scan_matching_main.py``. Both run, alternating
in one process (so the load of a shared machine hits both alike), on the same Intel scan pairs
(``reference+noise`` seed 0; 150 pairs 1, 3, 10 or 200 scans apart, seeded), with the method's
five starts, screening and coarse stride; every field of every result is compared bit for bit.

Usage::

    PYTHONPATH=. python scripts/bench_icp_versions.py --other /tmp/scan_matching_main.py
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from loopgraph.frontend import icp_multistart  # noqa: E402
from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402
from loopgraph.frontend.scan_geometry import line_normals, scan_points  # noqa: E402


def load_module(path: Path, name: str = "other_scan_matching"):
    """The module in the file ``path``, under ``name`` (beside this tree's own modules)."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    """Print the CPU seconds of both versions, their ratio and whether the results are identical."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--other", type=Path, required=True, help="a file defining icp_2d_multistart")
    parser.add_argument("--rounds", type=int, default=6)
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    other = load_module(args.other)
    path = data_root() / "carmen" / "intel-corrected.log.gz"
    sequence, _ = load_sequence(path, {"odometry": "reference+noise", "seed": 0})
    rng = np.random.default_rng(0)
    n = len(sequence.frames)
    pairs = [(int(i), int(min(n - 1, i + rng.choice([1, 3, 10, 200])))) for i in rng.integers(0, n - 1, 150)]
    points = {}
    for k in sorted({k for pair in pairs for k in pair}):
        p = scan_points(sequence.frames[k].scan)
        tree = cKDTree(p)
        points[k] = (p, tree, line_normals(p, tree))
    starts = np.radians((0.0, 20.0, -20.0, 40.0, -40.0))

    def run(module) -> list:
        out = []
        for i, j in pairs:
            source, (target, tree, normals) = points[j][0], points[i]
            r = module.icp_2d_multistart(
                source,
                target,
                starts,
                inlier_distance=0.1,
                target_tree=tree,
                target_normals=normals,
                screen=((3, 0.3), (8, 0.4)),
                coarse_stride=max(1, len(source) // 60),
            )
            out.append(
                (r.T_target_source, r.information, r.inlier_fraction, r.rmse, r.converged, r.iterations)
            )
        return out

    seconds = {"this": 0.0, "other": 0.0}
    results = {}
    for k in range(args.rounds):
        order = (("this", icp_multistart), ("other", other))
        for name, module in order if k % 2 == 0 else order[::-1]:
            start = time.process_time()
            results[name] = run(module)
            seconds[name] += time.process_time() - start
    same = all(
        all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(a, b, strict=True))
        for a, b in zip(results["this"], results["other"], strict=True)
    )
    print(
        f"CPU over {args.rounds} x {len(pairs)} pairs: this {seconds['this']:.2f} s, other "
        f"{seconds['other']:.2f} s, ratio {seconds['this'] / seconds['other']:.3f}; bit-identical: {same}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
