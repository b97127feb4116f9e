"""The loop benchmark's table: methods x datasets of ``loopgraph.detect`` cells, and iBoW-LCD's row.

Written from a sweep's ``detect`` records (``eval.sweep.benchmark_reports``): the sweep spec
``scripts/sweeps/loops.toml`` (``report = "loops"``) and ``scripts/bench_loops.py``, which runs
it. A row is one cell: ``method``, ``dataset`` (a name of ``DATASETS``), ``status`` (``"ok"``,
``"outside assumptions (pinhole frames)"``, ``"n/a (...)"`` or another word) and, when it ran,
the figures of ``loopgraph detect``'s ``metrics.json`` named in ``FIGURES``.
"""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np

from loopgraph.eval.ibow_lcd import ibow_lcd_scores, read_ibow_lcd
from loopgraph.eval.loop_metrics import evaluate_loops
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix

__all__ = [
    "DATASETS",
    "IBOW_TRUTH",
    "NEEDS",
    "PANORAMA_ONLY",
    "FIGURES",
    "cell_status",
    "cell_text",
    "ibow_row",
    "markdown",
]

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


FIGURES = (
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
"""The figures of a detect cell the table reads."""


def cell_status(method: str, dataset: str) -> str:
    """``"ok"``, or the mark of a method run outside its assumptions on that dataset."""
    is_lip6 = DATASETS[dataset][0] != "synthetic"
    return "outside assumptions (pinhole frames)" if method in PANORAMA_ONLY and is_lip6 else "ok"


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


def _figure(row: dict, key: str, digits: int) -> str:
    """A figure of a row, "—" when it is missing or undefined (a precision with nothing accepted)."""
    value = row.get(key)
    return "—" if value is None else f"{value:.{digits}f}"


def cell_text(row: dict | None) -> str:
    if row is None:
        return "—"
    if "recall_at_100_precision" not in row:
        return row["status"]
    mark = " †" if row["status"].startswith("outside") else ""
    return (
        f"{100 * row['recall_at_100_precision']:.1f} % · {row['pr_auc']:.3f} · "
        f"{row['ms_per_frame_mean']:.1f} / {row['ms_per_frame_last10']:.1f} ms{mark}"
    )


def markdown(rows: list[dict], command: str, datasets: list[str] | None = None) -> str:
    """The benchmark page: one table, methods x datasets, then the per-cell figures.

    ``datasets`` are the columns (default every name of ``DATASETS``).
    """
    datasets = list(DATASETS) if datasets is None else datasets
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
        "frames back. † outside the method's assumptions (`fs`, `gist`, `hog` and `appearance-map` assume",
        "360° panoramas; Lip6 is a pinhole camera). iBoW-LCD: its published per-frame output scored by",
        "the same function (score = RANSAC inliers, 0 when unverified; its time is the one it reports,",
        "on its authors' machine).",
        "",
        "| method | " + " | ".join(datasets) + " |",
        "|---|" + "---|" * len(datasets),
    ]
    for method in methods:
        lines.append(f"| {method} | " + " | ".join(cell_text(by.get((method, d))) for d in datasets) + " |")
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
        accept = "—"
        if "accept_precision" in r:
            accept = f"{_figure(r, 'accept_precision', 3)} / {_figure(r, 'accept_recall', 3)}"
        p95 = _figure(r, "ms_per_frame_p95", 1)
        lines.append(
            f"| {r['method']} | {r['dataset']} | {100 * r['recall_at_100_precision']:.2f} % | "
            f"{r['pr_auc']:.4f} | "
            f"{r['average_precision']:.4f} | {accept} | {r['ms_per_frame_mean']:.2f} | "
            f"{r['ms_per_frame_last10']:.2f} | {p95} |"
        )
    return "\n".join(lines) + "\n"
