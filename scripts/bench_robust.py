"""Outlier benchmark of the robust back end: graphs x added wrong loops x robust options x seeds.

A thin command line over ``loopgraph.eval.benchmarking`` (``robust_cells``, ``robust_report``).
Every cell (graph, outliers, seed, option) is solved once and cached as JSON under
``OUT/cells/``, so a long run can be stopped and resumed or split across processes (give each a
different ``--graphs``); PCM's decision is cached per (graph, outliers, seed) and shared by the
``pcm+`` options (its time is added to theirs). After each cell the summary
``bench_robust.md`` / ``.json`` is rewritten from all cached cells; ``bench_robust.png`` at the
end (or with ``--report``).

Metrics: ATE (rigid Umeyama alignment of positions, RMSE [m]) against the ground truth, or
against the outlier-free least-squares solve where a graph has none (intel); the ratio to the
outlier-free least-squares ATE; precision and recall of loop acceptance (a correct loop is one
of the graph's own loops, a wrong one a planted outlier; precision is 1 when nothing is
accepted); solve time [s]. ``--isam`` adds iSAM2 on city10000: per-step time and the final
error against the batch solve. ``--isam-kernels K ...`` solves the chosen graphs, levels and seeds
incrementally (iSAM2) with each kernel K instead of the batch grid, cached as
``OUT/cells/isam_<graph>_<kind>_<level>_<seed>_<K>.json``.

Usage::

    python scripts/bench_robust.py --out bench_out --graphs manhattan --levels 0 1000 --seeds 0
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from loopgraph.backend.config import INCREMENTAL_OPTIONS, ROBUST_OPTIONS
from loopgraph.backend.g2o import read_g2o
from loopgraph.backend.graph_datasets import (
    VERTIGO_GRAPHS,
    WHEEL_GRAPHS,
    BenchmarkGraph,
    load_vertigo,
    load_wheel,
)
from loopgraph.eval.benchmarking.robust_cells import (
    clean_reference,
    isam_city10000,
    run_grid,
    run_isam_kernels,
)
from loopgraph.eval.benchmarking.robust_report import report, worst_case_table
from loopgraph.eval.benchmarking.wrong_loops import OUTLIER_KINDS
from loopgraph.frontend.atomic import atomic_write_text
from loopgraph.frontend.datasets.data_root import data_root

__all__ = ["main"]

EDGE_ONLY = {"manhattan-edges": "manhattan"}
"""Graphs read from a copy of a Vertigo graph without its vertex lines (written under
``OUT/edge_only/`` at run time), so the initial guess is composed along the edges."""
GRAPHS = tuple(VERTIGO_GRAPHS) + tuple(WHEEL_GRAPHS) + tuple(EDGE_ONLY)
LEVELS = (0, 10, 100, 500, 1000)
SEEDS = (0, 1, 2)


def _edge_only(name: str, data_root: Path, out: Path) -> BenchmarkGraph:
    """``EDGE_ONLY[name]`` read back from a copy without its ``VERTEX_*`` lines, with its truth."""
    base = load_vertigo(EDGE_ONLY[name], data_root / "posegraphs")
    source = data_root / "posegraphs" / VERTIGO_GRAPHS[EDGE_ONLY[name]][0]
    edges = [line for line in source.read_text().splitlines() if not line.startswith("VERTEX")]
    path = out / "edge_only" / f"{name}.g2o"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "\n".join(edges) + "\n")
    return BenchmarkGraph(name, read_g2o(path), base.truth)


def _load(name: str, data_root: Path, out: Path) -> BenchmarkGraph:
    if name in EDGE_ONLY:
        return _edge_only(name, data_root, out)
    if name in VERTIGO_GRAPHS:
        return load_vertigo(name, data_root / "posegraphs")
    import gtsam  # only to find the wheel's data folder

    files = WHEEL_GRAPHS[name]
    return load_wheel(name, gtsam.findExampleDataFile(files[0]), gtsam.findExampleDataFile(files[1]))


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the benchmark; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    parser.add_argument("--data-root", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--graphs", nargs="+", default=list(GRAPHS), choices=GRAPHS)
    parser.add_argument("--levels", nargs="+", type=int, default=list(LEVELS))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--options", nargs="+", default=list(ROBUST_OPTIONS), choices=ROBUST_OPTIONS)
    parser.add_argument("--kind", default="random", choices=OUTLIER_KINDS)
    parser.add_argument("--isam", action="store_true", help="also time iSAM2 on city10000")
    parser.add_argument(
        "--isam-kernels", nargs="+", default=None, choices=INCREMENTAL_OPTIONS, help="iSAM2 with each kernel"
    )
    parser.add_argument(
        "--cell-timeout", type=float, default=900.0, help="seconds a cell may run before it is timed out"
    )
    parser.add_argument("--report", action="store_true", help="only rewrite the summary and plot")
    parser.add_argument(
        "--worst", default=None, choices=ROBUST_OPTIONS, help="print an option's mean, worst table"
    )
    args = parser.parse_args(argv)
    args.data_root = data_root(args.data_root)
    cells = args.out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    if args.worst:
        print(worst_case_table(cells, args.worst), end="")
        return 0
    if args.report:
        report(args.out, plot=True)
        return 0
    if args.isam and not (args.out / "isam_city10000.json").exists():
        isam_city10000(_load("city10000", args.data_root, args.out), args.out / "isam_city10000.json")
        report(args.out, plot=False)
    for name in args.graphs:
        bench = _load(name, args.data_root, args.out)
        clean = clean_reference(bench, cells)
        truth = bench.truth if bench.truth is not None else np.load(cells / f"{name}_clean.npy")
        print(
            f"{name}: {len(bench.graph)} nodes, {len(bench.graph.loops)} loops, clean ATE {clean['ate']:.4f}",
            flush=True,
        )
        if args.isam_kernels:
            run_isam_kernels(bench, truth, cells, args.levels, args.seeds, args.isam_kernels, args.kind)
            report(args.out, plot=False)
            continue
        run_grid(bench, truth, cells, args.levels, args.seeds, args.options, args.kind, args.cell_timeout,
                 after_cell=lambda: report(args.out, plot=False))  # fmt: skip
    report(args.out, plot=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
