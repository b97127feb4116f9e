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
import platform  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from loopgraph.eval.api import detect  # noqa: E402
from loopgraph.eval.ibow_lcd import ibow_lcd_scores, read_ibow_lcd  # noqa: E402
from loopgraph.eval.loop_metrics import evaluate_loops  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix  # noqa: E402
from loopgraph.frontend.methods import method_class  # noqa: E402

DATASETS = {
    # name: (source relative to the data root or "synthetic", dataset options, tolerance, min_gap)
    "lip6-angeli": ("lip6_outdoor", {"truth": "angeli"}, 10, 40),
    "lip6-tsintotas": ("lip6_outdoor", {"truth": "tsintotas"}, 10, 40),
    "synthetic-0": ("synthetic", {"seed": 0}, 0, 40),
    "synthetic-1": ("synthetic", {"seed": 1}, 0, 40),
    "synthetic-2": ("synthetic", {"seed": 2}, 0, 40),
}
IBOW_TRUTH = {"lip6-angeli": "groundtruth_angeli2008.mat", "lip6-tsintotas": "groundtruth_tsintotas.mat"}
NEEDS = {"laser-bayes": "scan"}  # sensors a method needs beyond images
PANORAMA_ONLY = {"fs", "appearance-map", "gist", "hog"}  # methods that assume 360-degree panoramas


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
        row = {
            "method": method,
            "dataset": dataset,
            "status": "outside assumptions (pinhole frames)" if method in PANORAMA_ONLY and is_lip6 else "ok",
            **{
                k: m[k]
                for k in (
                    "frames",
                    "recall_at_100_precision",
                    "pr_auc",
                    "average_precision",
                    "accept_precision",
                    "accept_recall",
                    "ms_per_frame_mean",
                    "ms_per_frame_last10",
                    "ms_per_frame_p95",
                    "queries_with_loops",
                )
            },
        }
    atomic_write_text(path, json.dumps(row, indent=2) + "\n")
    return row


def ibow_row(dataset: str, data: Path) -> dict:
    """iBoW-LCD's published output on Lip6, scored like every cell (score = inliers, gate off)."""
    _, _, tolerance, min_gap = DATASETS[dataset]
    output = read_ibow_lcd(data / "lip6_outdoor" / "ibow_lcd_loops.txt")
    truth = read_loop_matrix(data / "lip6_outdoor" / IBOW_TRUTH[dataset])
    evaluation = evaluate_loops(*ibow_lcd_scores(output, None), truth, tolerance, min_gap)
    return {
        "method": "iBoW-LCD (published output)",
        "dataset": dataset,
        "status": "reference",
        "frames": len(output.match),
        "recall_at_100_precision": evaluation.recall_at_full_precision,
        "pr_auc": evaluation.auc,
        "average_precision": evaluation.average_precision,
        "ms_per_frame_mean": float(np.mean(output.milliseconds)),
        "ms_per_frame_last10": float(np.mean(output.milliseconds[int(0.9 * len(output.milliseconds)) :])),
        "queries_with_loops": evaluation.queries_with_loops,
    }


def _cell(row: dict | None) -> str:
    if row is None:
        return "—"
    if "recall_at_100_precision" not in row:
        return row["status"]
    mark = " †" if row["status"].startswith("outside") else ""
    return (
        f"{100 * row['recall_at_100_precision']:.1f} % · {row['pr_auc']:.3f} · "
        f"{row['ms_per_frame_mean']:.1f} / {row['ms_per_frame_last10']:.1f} ms{mark}"
    )


def markdown(rows: list[dict], command: str) -> str:
    """The benchmark page: one table, methods x datasets, then the per-cell figures."""
    datasets = list(DATASETS)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    by = {(r["method"], r["dataset"]): r for r in rows}
    lines = [
        "# Loop detection: methods x datasets",
        "",
        f"Measured with `{command}` ({platform.machine()}, Python {platform.python_version()}, one BLAS "
        "thread, two shared cores).",
        "",
        "Each cell: recall at 100 % precision · PR-AUC · ms per frame (mean / mean over the last 10 % of the",
        "frames), features included. Scorer: `eval/loop_metrics.py` (every query with a true loop counts; a",
        "query without an answer scores 0; one best match per query). Lip6 Outdoor: ±10 frames, matches",
        "more than 40 frames back; synthetic world: its own 1.5 m radius truth, ±0 frames, more than 40",
        "frames back. † outside the method's assumptions (`fs` assumes 360° panoramas; Lip6 is a pinhole",
        "camera). iBoW-LCD: its published per-frame output scored by the same function (score = RANSAC",
        "inliers, 0 when unverified; its time is the one it reports, on its authors' machine).",
        "",
        "| method | " + " | ".join(datasets) + " |",
        "|---|" + "---|" * len(datasets),
    ]
    for method in methods:
        lines.append(f"| {method} | " + " | ".join(_cell(by.get((method, d))) for d in datasets) + " |")
    lines += [
        "",
        "## Per cell",
        "",
        "| method | dataset | R@100P | PR-AUC | AP | accept P / R | ms mean | ms last 10 % | ms p95 |",
    ]
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "recall_at_100_precision" not in r:
            continue
        accept = f"{r['accept_precision']:.3f} / {r['accept_recall']:.3f}" if "accept_precision" in r else "—"
        p95 = f"{r['ms_per_frame_p95']:.1f}" if "ms_per_frame_p95" in r else "—"
        lines.append(
            f"| {r['method']} | {r['dataset']} | {100 * r['recall_at_100_precision']:.2f} % | "
            f"{r['pr_auc']:.4f} | "
            f"{r['average_precision']:.4f} | {accept} | {r['ms_per_frame_mean']:.2f} | "
            f"{r['ms_per_frame_last10']:.2f} | {p95} |"
        )
    return "\n".join(lines) + "\n"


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
            print(f"{method:14s} {dataset:16s} {_cell(row)}", flush=True)
    rows += [ibow_row(d, data) for d in args.datasets if d in IBOW_TRUTH]
    command = "python scripts/bench_loops.py --out DIR --methods " + " ".join(args.methods)
    atomic_write_text(args.out / "bench_loops.json", json.dumps(rows, indent=2) + "\n")
    args.doc.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.doc, markdown(rows, command))
    print(f"wrote {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
