"""Side by side in one process: method ``laser-bayes`` with this tree's ICP batch and an older one.

Every call of ``scan_matching.icp_2d_targets`` the method makes (appearance search, tracking,
uniqueness test) runs twice, once with this tree's function and once with the one of an older
``frontend/scan_matching.py`` (e.g. main's, from ``git archive``), the order alternating call by
call; the results must be bit-identical (the script stops at the first difference). The CPU
time of each is summed, and the method's CPU ms per scan is reported as it would be with either:
the time outside the ICP batch, which both share, plus that version's ICP time. On a machine
shared with other work this compares far more tightly than two runs one after the other (the
other load falls on both versions alike). Only valid when the two trees differ in
``scan_matching.py`` alone (its imports from this tree must fit the old file), or, with
``--old-trees``, also in the targets' index: the old version is then given each target with a
``cKDTree`` over its points in place of its ``NearestGrid`` (built once per target outside the
timed calls, as the method builds its targets once), which is how main's targets were.

Usage::

    git -C /work/main show a53c3c6:frontend/scan_matching.py > /tmp/old_scan_matching.py
    PYTHONPATH=. python scripts/bench_icp_ab.py freiburg-079 --old /tmp/old_scan_matching.py \\
        --overrides '{"track_window": 30}'
    git -C /work/main show main:frontend/scan_matching.py > /tmp/main_scan_matching.py
    PYTHONPATH=. python scripts/bench_icp_ab.py intel --old /tmp/main_scan_matching.py --old-trees
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_icp_versions import load_module  # noqa: E402
from laser_bayes_loops import laser_sequence  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

_CALLERS = (
    "loopgraph.frontend.icp_multistart",
    "loopgraph.frontend.laser.alignment",
    "loopgraph.frontend.laser.ambiguity",
)


def _same(a, b) -> bool:
    """Whether two IcpResults are equal bit for bit."""
    return (
        a.T_target_source.tobytes() == b.T_target_source.tobytes()
        and a.information.tobytes() == b.information.tobytes()
        and np.float64(a.inlier_fraction).tobytes() == np.float64(b.inlier_fraction).tobytes()
        and np.float64(a.rmse).tobytes() == np.float64(b.rmse).tobytes()
        and (a.converged, a.iterations) == (b.converged, b.iterations)
    )


def run(log: str, seed: int, overrides: dict, old_path: Path, old_trees: bool = False) -> dict:
    """CPU ms per scan of the method with each ICP batch, and the calls compared (``old_trees``:
    the old batch gets the targets with a ``cKDTree`` as their index)."""
    import importlib

    from loopgraph.frontend import scan_matching
    from loopgraph.frontend.methods import make_method

    old = load_module(old_path, "old_scan_matching").icp_2d_targets
    new = scan_matching.icp_2d_targets
    cpu = {"old": 0.0, "new": 0.0}
    calls = [0]
    trees = {}  # id of a target's points -> (the points, kept alive, and their tree)

    def with_trees(targets):
        for points, _, _ in targets:
            if id(points) not in trees:
                trees[id(points)] = (points, cKDTree(points))
        return [(points, trees[id(points)][1], normals) for points, _, normals in targets]

    def both(source, targets, *args, **kwargs):
        order = (("old", old), ("new", new)) if calls[0] % 2 else (("new", new), ("old", old))
        calls[0] += 1
        out = {}
        given = {"old": with_trees(targets) if old_trees else targets, "new": targets}
        for name, function in order:
            start = time.process_time()
            out[name] = function(source, given[name], *args, **kwargs)
            cpu[name] += time.process_time() - start
        if not all(_same(a, b) for a, b in zip(out["old"], out["new"], strict=True)):
            raise SystemExit(f"{log}: ICP call {calls[0]} differs between the two versions")
        return out["new"]

    for name in _CALLERS:
        importlib.import_module(name).icp_2d_targets = both
    sequence = laser_sequence(log, seed)
    method = make_method("laser-bayes", overrides)
    start = time.process_time()
    for frame in sequence.frames:
        method.observe(frame)
    total = time.process_time() - start
    shared = total - cpu["old"] - cpu["new"]
    scans = len(sequence.frames)
    return {
        "log": log,
        "scans": scans,
        "icp_calls": calls[0],
        "loops": len(method.finish()),
        "old_ms_per_scan": 1000 * (shared + cpu["old"]) / scans,
        "new_ms_per_scan": 1000 * (shared + cpu["new"]) / scans,
        "icp_old_ms_per_scan": 1000 * cpu["old"] / scans,
        "icp_new_ms_per_scan": 1000 * cpu["new"] / scans,
    }


def main(argv: list[str] | None = None) -> int:
    """Print one JSON line per log."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", help="CARMEN log names (e.g. aces) or 'synthetic'")
    parser.add_argument("--old", type=Path, required=True, help="an older frontend/scan_matching.py")
    parser.add_argument("--old-trees", action="store_true", help="give the old version cKDTree targets")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--overrides", default="{}", help="JSON of LaserBayesConfig fields")
    args = parser.parse_args(argv)
    if not args.old.is_file():
        parser.error(f"{args.old}: no such file")
    logging.disable(logging.WARNING)
    for log in args.logs:
        result = run(log, args.seed, json.loads(args.overrides), args.old, args.old_trees)
        print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
