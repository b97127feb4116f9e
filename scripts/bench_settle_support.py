"""Which benchmark cells the settle's support rule changes (``backend.staged``, step 4).

Each cell (a benchmark graph with ``add_outliers``' wrong loops) is solved with ``staged`` as it
is, counting the settle rounds whose kept set differs from the rule-free one (the loops that fit
or nearly fit, with no support asked); a cell where no round differs has exactly the rule-free
decisions. Where some round differs, the cell is solved rule-free too and both are reported:
ATE [m] against the truth (intel: its outlier-free least-squares solve), precision, recall and
loops kept. One JSON line a cell in ``--out`` (resumable).

Usage::

    python scripts/bench_settle_support.py --out cells.jsonl --cells manhattan:random:1000:2 ...
    python scripts/bench_settle_support.py --out cells.jsonl --grid     # the robust benchmark's 196
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from loopgraph.backend import staged  # noqa: E402
from loopgraph.backend.config import STAGED  # noqa: E402
from loopgraph.backend.graph_datasets import BENCHMARK_GRAPHS, load_benchmark_graph  # noqa: E402
from loopgraph.backend.solve import solve_robust  # noqa: E402
from loopgraph.eval.benchmarking.robust_cells import precision_recall  # noqa: E402
from loopgraph.eval.benchmarking.wrong_loops import OUTLIER_KINDS, add_outliers  # noqa: E402
from loopgraph.eval.metrics import ate_rmse  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402

_next_keep = staged._next_keep


def _rule_free(result, allowed, tried, gate, backing):
    return _next_keep(result, allowed, tried, gate, staged._Backing(backing.graph, None, backing.supported))


def grid() -> list[str]:
    """The robust benchmark's cells: every graph, outlier-free once, each kind at 10, 100, 1000, seeds 0-2."""
    cells = []
    for name in BENCHMARK_GRAPHS:
        cells.append(f"{name}:random:0:0")
        levels = [(kind, level) for kind in OUTLIER_KINDS for level in (10, 100, 1000)]
        cells += [f"{name}:{kind}:{level}:{seed}" for kind, level in levels for seed in (0, 1, 2)]
    return cells


def figures(result, truth: np.ndarray, wrong: np.ndarray) -> list:
    return [ate_rmse(result.poses, truth), *precision_recall(result.loop_accepted, wrong),
            int(result.loop_accepted.sum())]  # fmt: skip


def run_cell(cell: str, posegraphs: Path) -> dict:
    name, kind, level, seed = cell.split(":")
    bench = load_benchmark_graph(name, posegraphs)
    graph, wrong = add_outliers(bench.graph, int(level), kind, int(seed))
    truth = bench.truth if bench.truth is not None else solve_robust(bench.graph, "none").poses
    rounds = [0]

    def counting(result, allowed, tried, gate, backing):
        free = _rule_free(result, allowed, tried.copy(), gate, backing)
        keep = _next_keep(result, allowed, tried, gate, backing)
        rounds[0] += (free is None) != (keep is None) or (keep is not None and not np.array_equal(free, keep))
        return keep

    row = {"cell": cell}
    staged._next_keep = counting
    try:
        tick = time.process_time()
        result = solve_robust(graph, STAGED)
        row["cpu_s"] = time.process_time() - tick
    finally:
        staged._next_keep = _next_keep
    row["rounds_changed"] = rounds[0]
    row["with_rule"] = figures(result, truth, wrong)
    if rounds[0]:
        staged._next_keep = _rule_free
        try:
            free = solve_robust(graph, STAGED)
        finally:
            staged._next_keep = _next_keep
        row["rule_free"] = figures(free, truth, wrong)
        row["same_loops"] = bool(np.array_equal(free.loop_accepted, result.loop_accepted))
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="JSON lines, one a cell (resumable)")
    parser.add_argument("--cells", nargs="*", default=[], help="GRAPH:KIND:LEVEL:SEED")
    parser.add_argument("--grid", action="store_true", help="add the robust benchmark's 196 cells")
    args = parser.parse_args(argv)
    done = set()
    if args.out.exists():
        done = {json.loads(line)["cell"] for line in args.out.read_text().splitlines() if line.strip()}
    cells = list(dict.fromkeys(args.cells + (grid() if args.grid else [])))
    for cell in cells:
        if cell in done:
            continue
        row = run_cell(cell, data_root() / "posegraphs")
        print(json.dumps(row), flush=True)
        with args.out.open("a") as handle:  # one complete line a cell: a stopped run resumes
            handle.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
