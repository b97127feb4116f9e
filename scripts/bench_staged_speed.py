"""CPU time of the staged default against plain least squares, side by side in one process.

The issue's speed targets for the default (``docs/benchmarks/robust.md``): within 2x of plain
least squares on every outlier-free benchmark graph, and within 60 s on one core for Manhattan +
1000 random wrong loops. The machine this runs on is shared, so the figures are process CPU
seconds (``time.process_time``, one BLAS thread), which other jobs on the same cores do not
inflate the way they inflate wall time; each pair (``none``, ``staged``) is solved back to back
on the same graph, ``--repeats`` times, and the median is reported.

Writes ``OUT/bench_staged_speed.json`` and ``.md`` (a table per block).

Usage::

    OMP_NUM_THREADS=1 python scripts/bench_staged_speed.py --out bench_speed
    OMP_NUM_THREADS=1 python scripts/bench_staged_speed.py --out bench_speed --graphs manhattan \
        --outliers 1000 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from loopgraph.backend.graph_datasets import BENCHMARK_GRAPHS, load_benchmark_graph
from loopgraph.backend.gtsam_adapter import optimize
from loopgraph.backend.pose_graph import PoseGraph
from loopgraph.backend.solve import solve_robust
from loopgraph.eval.benchmarking.robust_cells import precision_recall
from loopgraph.eval.benchmarking.wrong_loops import add_outliers
from loopgraph.frontend.atomic import atomic_write_text
from loopgraph.frontend.datasets.data_root import data_root

__all__ = ["main"]


def _cpu(fn):
    """(result, CPU seconds) of ``fn()``."""
    tick = time.process_time()
    result = fn()
    return result, time.process_time() - tick


def _fresh(graph: PoseGraph) -> PoseGraph:
    return graph.with_constraints(list(graph.constraints))


def main(argv: list[str] | None = None) -> int:
    """Measure and write the tables; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench_speed"))
    parser.add_argument("--data-root", type=Path, default=None)
    parser.add_argument("--graphs", nargs="+", default=list(BENCHMARK_GRAPHS), choices=BENCHMARK_GRAPHS)
    parser.add_argument("--outliers", type=int, default=0, help="random wrong loops added (0: outlier-free)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    root = data_root(args.data_root)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_staged_speed.json"
    rows = json.loads(path.read_text()) if path.exists() else []
    for name in args.graphs:
        bench = load_benchmark_graph(name, root / "posegraphs")
        for seed in args.seeds if args.outliers else [0]:
            graph, is_outlier = add_outliers(bench.graph, args.outliers, "random", seed)
            plain, staged, accepted = [], [], None
            for _ in range(args.repeats):
                # a fresh constraints tuple for each call: no solve reuses the factors another built
                fresh = _fresh(graph)
                plain.append(_cpu(lambda g=fresh: optimize(g, "none"))[1])
                fresh = _fresh(graph)
                result, seconds = _cpu(lambda g=fresh: solve_robust(g, "staged"))
                staged.append(seconds)
                accepted = result.loop_accepted
            precision, recall = precision_recall(accepted, is_outlier)
            row = {
                "graph": name,
                "outliers": args.outliers,
                "seed": seed,
                "none_cpu_s": float(np.median(plain)),
                "staged_cpu_s": float(np.median(staged)),
                "precision": precision,
                "recall": recall,
            }
            row["ratio"] = row["staged_cpu_s"] / row["none_cpu_s"]
            print(f"{name} +{args.outliers} seed {seed}: none {row['none_cpu_s']:.2f} s, staged "
                  f"{row['staged_cpu_s']:.2f} s ({row['ratio']:.2f}x)", flush=True)  # fmt: skip
            rows = [r for r in rows if (r["graph"], r["outliers"], r["seed"]) != (name, args.outliers, seed)]
            rows.append(row)
    rows.sort(key=lambda r: (r["outliers"], r["graph"], r["seed"]))
    atomic_write_text(path, json.dumps(rows, indent=1) + "\n")
    lines = ["| graph | random wrong loops | seed | `none` CPU [s] | `staged` CPU [s] | ratio | P | R |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        cells = (r["graph"], r["outliers"], r["seed"], f"{r['none_cpu_s']:.2f}", f"{r['staged_cpu_s']:.2f}",
                 f"{r['ratio']:.2f}", f"{r['precision']:.4f}", f"{r['recall']:.4f}")  # fmt: skip
        lines.append("| " + " | ".join(map(str, cells)) + " |")
    atomic_write_text(args.out / "bench_staged_speed.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
