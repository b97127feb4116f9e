"""ICP's nearest-neighbour search alone: ``nearest_grid`` against ``cKDTree`` on the method's own queries.

Method ``laser-bayes`` runs on a log; every ``--every``-th correspondence search of its ICP
batch (``nearest_grid.query_stacked``, one per iteration for all runs) is answered again by the
targets' ``cKDTree`` (one ``query(..., distance_upper_bound=gate)`` per stretch of runs onto one
target, as ``scan_matching`` did before the grid) and by grids of each ``--strips`` width (built
once per target, outside the timing), in alternating order; every answer must equal the tree's
bit for bit (the script stops at the first that does not). Prints the CPU ns a query point of
each and its ratio to the tree's, side by side in one process, and how many points tied
exactly (put to the tree). The compiled kernel is loaded before the timing starts.

Usage::

    PYTHONPATH=. python scripts/bench_nearest_grid.py intel --every 4 --strips 0.3 0.7 1.0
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
from laser_bayes_loops import laser_sequence  # noqa: E402

from loopgraph.frontend import nearest_grid, scan_matching  # noqa: E402


def _by_tree(stacked, queries, grid_of, gate):
    """The answers of the targets' trees, per stretch of rows onto one target."""
    K, P = queries.shape[:2]
    dist, idx = np.empty((K, P)), np.empty((K, P), dtype=np.intp)
    ends = [*(np.flatnonzero(grid_of[1:] != grid_of[:-1]) + 1).tolist(), K]
    start = 0
    for end in ends:
        tree = stacked.trees[grid_of[start]]
        d, i = tree.query(queries[start:end].reshape(-1, 2), distance_upper_bound=gate)
        dist[start:end], idx[start:end] = d.reshape(-1, P), i.reshape(-1, P)
        start = end
    return dist, idx


def run(log: str, seed: int, every: int, strips: list[float]) -> dict:
    """CPU ns a query point of the tree and of each strip width, over the sampled searches."""
    from loopgraph.frontend.methods import make_method

    original = scan_matching.query_stacked
    grids = {}  # (id of a tree, strip) -> its grid (the tree is kept alive by its target)
    cpu = {"tree": 0.0, **{f"grid {s}": 0.0 for s in strips}}
    counts = {"calls": 0, "sampled": 0, "points": 0, "tied": 0}

    def stacked_with(stacked, strip):
        for tree in stacked.trees:
            if (id(tree), strip) not in grids:
                grids[id(tree), strip] = nearest_grid.grid(tree.data, tree, strip=strip)
        return nearest_grid.stack([grids[id(tree), strip] for tree in stacked.trees])

    def sampled(stacked, queries, grid_of, gate):
        counts["calls"] += 1
        if counts["calls"] % every:
            return original(stacked, queries, grid_of, gate)
        queries = np.ascontiguousarray(queries)
        by_strip = {f"grid {s}": stacked_with(stacked, s) for s in strips}
        names = list(cpu) if counts["sampled"] % 2 else list(cpu)[::-1]
        answers = {}
        for name in names:
            start = time.process_time()
            if name == "tree":
                answers[name] = _by_tree(stacked, queries, grid_of, gate)
            else:
                answers[name] = nearest_grid.query_stacked(by_strip[name], queries, grid_of, gate)
            cpu[name] += time.process_time() - start
        dist, idx = answers["tree"]
        for name in names:
            if answers[name][0].tobytes() != dist.tobytes() or not np.array_equal(answers[name][1], idx):
                raise SystemExit(f"{log}: search {counts['calls']}: {name} differs from the tree")
        grid_of = np.ascontiguousarray(grid_of, dtype=np.int64)
        counts["tied"] += int(nearest_grid._query(queries, grid_of, float(gate), *stacked[:-1])[2].sum())
        counts["sampled"] += 1
        counts["points"] += queries.shape[0] * queries.shape[1]
        return answers["tree"]

    nearest_grid.grid(np.zeros((3, 2))).query(np.zeros((1, 2)), 1.0)  # load the compiled kernel
    scan_matching.query_stacked = sampled
    try:
        sequence = laser_sequence(log, seed)
        method = make_method("laser-bayes", {})
        for frame in sequence.frames:
            method.observe(frame)
    finally:
        scan_matching.query_stacked = original
    points = max(counts["points"], 1)
    return {
        "log": log,
        **counts,
        **{f"{name} ns a point": 1e9 * v / points for name, v in cpu.items()},
        **{f"{name} / tree": v / cpu["tree"] for name, v in cpu.items() if name != "tree"},
    }


def main(argv: list[str] | None = None) -> int:
    """Print one JSON line per log."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", help="CARMEN log names (e.g. aces) or 'synthetic'")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=4, help="sample every N-th search")
    parser.add_argument("--strips", type=float, nargs="+", default=[nearest_grid.STRIP])
    args = parser.parse_args(argv)
    if args.every < 1 or any(s <= 0 for s in args.strips):
        parser.error("--every must be at least 1 and the strip widths positive")
    logging.disable(logging.WARNING)
    for log in args.logs:
        result = run(log, args.seed, args.every, args.strips)
        rounded = {k: round(v, 3) if isinstance(v, float) else v for k, v in result.items()}
        print(json.dumps(rounded), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
