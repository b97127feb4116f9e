"""Loop-detection benchmark: methods x datasets through ``loopgraph.detect``, and the iBoW-LCD row.

Every cell is one ``loopgraph.detect`` run scored by the one convention of
``eval/loop_metrics.py`` (every query with a true loop counts, no answer = score 0):

- Lip6 Outdoor with the Angeli and the Tsintotas ground truth: ±10 frames, matches more than 40
  frames back (the protocol iBoW-LCD's reference figure uses);
- the synthetic world at seeds 0, 1, 2 (its own radius truth, ±0 frames, matches more than 40
  frames back).

Figures per cell: recall at 100 % precision, PR-AUC, average precision, and milliseconds per
frame on one BLAS thread, features included (mean, and mean over the last 10 % of the frames so
that growth with the map shows). A method that needs data a dataset lacks (``laser-bayes`` on
images only) gets "n/a"; a method run outside its assumptions (``fs`` on Lip6's pinhole frames
assumes 360° panoramas) is marked. iBoW-LCD's published per-frame output is scored by the same
function (its time is its own reported processing time, on its authors' machine).

Cells are cached under ``--out`` (one JSON each), so an interrupted run resumes; ``--methods``
adds rows by name. Writes ``--doc`` (default ``docs/benchmarks/loops.md``). Usage::

    python scripts/bench_loops.py --out /tmp/bench_loops [--methods fs laser-bayes] [--doc FILE]
"""

from __future__ import annotations

import os

# One BLAS thread, as the figures say (must precede the numpy import).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from loopgraph.eval.api import detect  # noqa: E402
from loopgraph.eval.benchmarking.loop_report import (  # noqa: E402
    DATASETS,
    FIGURES,
    IBOW_TRUTH,
    NEEDS,
    cell_status,
    cell_text,
    ibow_row,
    markdown,
)
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402
from loopgraph.frontend.methods import method_class  # noqa: E402


def _source(name: str, data: Path) -> str:
    source = DATASETS[name][0]
    return source if source == "synthetic" else str(data / source)


def run_cell(method: str, dataset: str, data: Path, cells: Path) -> dict:
    """One (method, dataset) cell, from the cache when it is there."""
    path = cells / f"{method}__{dataset}.json"
    if path.is_file():
        return json.loads(path.read_text())
    source, options, tolerance, min_gap = DATASETS[dataset]
    is_lip6 = source != "synthetic"
    if method in NEEDS and is_lip6:
        row = {"method": method, "dataset": dataset, "status": f"n/a (needs {NEEDS[method]})"}
    else:
        result = detect(
            _source(dataset, data),
            method=method,
            dataset_options=options,
            tolerance=tolerance,
            min_gap=min_gap,
        )
        m = result.metrics
        row = {"method": method, "dataset": dataset, "status": cell_status(method, dataset)}
        row.update({k: m[k] for k in FIGURES})
    atomic_write_text(path, json.dumps(row, indent=2) + "\n")
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="cache folder (one JSON per cell)")
    parser.add_argument("--methods", nargs="+", default=["fs", "laser-bayes"], help="registered method names")
    parser.add_argument("--datasets", nargs="+", default=list(DATASETS), choices=list(DATASETS))
    parser.add_argument("--data", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--doc", type=Path, default=Path("docs/benchmarks/loops.md"), help="markdown page")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    data = data_root(args.data)
    for method in args.methods:
        method_class(method)  # unknown names fail before any work
    cells = args.out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    rows = []
    for method in args.methods:
        for dataset in args.datasets:
            row = run_cell(method, dataset, data, cells)
            rows.append(row)
            print(f"{method:14s} {dataset:16s} {cell_text(row)}", flush=True)
    rows += [ibow_row(d, data) for d in args.datasets if d in IBOW_TRUTH]
    command = "python scripts/bench_loops.py --out DIR --methods " + " ".join(args.methods)
    atomic_write_text(args.out / "bench_loops.json", json.dumps(rows, indent=2) + "\n")
    args.doc.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.doc, markdown(rows, command))
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
