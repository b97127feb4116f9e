"""The robust benchmark's report: its cells summarised.

The cells are JSON files in one folder, as ``eval.sweep.benchmark_reports.robust_row`` writes
them from a sweep's records: ``cell_*.json`` (batch solves), ``isam_*.json`` (incremental ones)
and each graph's outlier-free reference (``robust_cells.clean_reference``). ``summary`` averages
the batch cells over seeds per (kind, graph, option, outliers) and counts the timed-out ones
apart; ``markdown`` writes the tables; ``report`` rewrites ``bench_robust.md`` / ``.json`` with
the iSAM2 sections (every incremental cell, and each beside its batch twin) and, on request, one
plot per outlier kind (``bench_robust.png`` for random outliers, ``bench_robust_<kind>.png`` for
the others).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from loopgraph.backend.config import ROBUST_OPTIONS
from loopgraph.eval.benchmarking.robust_cells import read_json, write_json
from loopgraph.eval.benchmarking.wrong_loops import OUTLIER_KINDS
from loopgraph.frontend.atomic import atomic_write_text

__all__ = ["summary", "markdown", "report", "worst_case_table"]


def summary(cells: Path) -> tuple[list[dict], dict]:
    """Rows of the cached cells averaged over seeds per (kind, graph, option, outliers)."""
    every = [json.loads(p.read_text()) for p in sorted(cells.glob("cell_*.json"))]
    late: dict[tuple, list[float]] = {}  # the time limits [s] the cells of a group ran past
    for r in every:
        if r.get("timed_out"):
            late.setdefault((r["kind"], r["graph"], r["option"], r["outliers"]), []).append(r["limit"])
    rows = [r for r in every if not r.get("timed_out")]
    clean = {p.name[: -len("_clean.json")]: json.loads(p.read_text()) for p in cells.glob("*_clean.json")}
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["kind"], r["graph"], r["option"], r["outliers"]), []).append(r)
    table = []
    for (kind, graph, option, level), rs in groups.items():
        ate = np.array([r["ate"] for r in rs])
        limits = late.pop((kind, graph, option, level), [])
        table.append(
            {
                "kind": kind,
                "graph": graph,
                "option": option,
                "outliers": level,
                "seeds": len(rs),
                "ate_mean": float(ate.mean()),
                "ate_max": float(ate.max()),
                # without truth the clean solve is the reference itself (ATE 0): no ratio
                "ate_ratio": float(ate.mean() / clean[graph]["ate"])
                if clean.get(graph, {}).get("has_truth")
                else None,
                "precision": float(np.mean([r["precision"] for r in rs])),
                "precision_min": float(np.min([r["precision"] for r in rs])),
                "recall": float(np.mean([r["recall"] for r in rs])),
                "recall_min": float(np.min([r["recall"] for r in rs])),
                "seconds": float(np.mean([r["seconds"] for r in rs])),
                "timed_out": len(limits),
                "limit": min(limits, default=None),
            }
        )
    for (kind, graph, option, level), limits in late.items():  # groups no cell of which finished
        row = {"kind": kind, "graph": graph, "option": option, "outliers": level}
        table.append({**row, "seeds": 0, "timed_out": len(limits), "limit": min(limits)})
    table.sort(key=lambda r: (_kind_order(r["kind"]), r["graph"], _order(r["option"]), r["outliers"]))
    return table, clean


def _kind_order(kind: str) -> int:  # OUTLIER_KINDS order, unknown kinds last
    return OUTLIER_KINDS.index(kind) if kind in OUTLIER_KINDS else len(OUTLIER_KINDS)


def _order(option: str) -> int:  # ROBUST_OPTIONS order, unknown options last
    return ROBUST_OPTIONS.index(option) if option in ROBUST_OPTIONS else len(ROBUST_OPTIONS)


def _pivot_cell(r: dict | None) -> str:
    """One option at one level in the overview: ATE ratio (or ATE [m] without truth), P, R."""
    if r is None:
        return ""
    if not r["seeds"]:
        return f"timed out (> {r['limit']:.0f} s)"
    ate = f"{r['ate_mean']:.3f} m" if r["ate_ratio"] is None else f"{r['ate_ratio']:.3f}"
    late = f" ({r['timed_out']} t/o > {r['limit']:.0f} s)" if r["timed_out"] else ""
    return f"{ate} · {r['precision']:.3f} · {r['recall']:.3f}{late}"


def _overview(rows: list[dict], graph: str) -> list[str]:
    """Options x outlier levels of one graph and kind."""
    levels = sorted({r["outliers"] for r in rows})
    cells = {(r["option"], r["outliers"]): r for r in rows}
    lines = [f"### {graph}", "", "| option | " + " | ".join(f"{lv} outliers" for lv in levels) + " |"]
    lines.append("|---|" + "---:|" * len(levels))
    for option in sorted({r["option"] for r in rows}, key=_order):
        values = " | ".join(_pivot_cell(cells.get((option, lv))) for lv in levels)
        lines.append(f"| {option} | {values} |")
    return lines + [""]


def _full_row(r: dict) -> str:
    head = f"| {r['graph']} | {r['option']} | {r['outliers']} | {r['seeds']} |"
    if not r["seeds"]:
        return f"{head} timed out ({r['timed_out']} seeds, > {r['limit']:.0f} s) | | | | |"
    ratio = "" if r["ate_ratio"] is None else f"{r['ate_ratio']:.3f}"
    if r["timed_out"]:
        ratio += f" ({r['timed_out']} seeds timed out, > {r['limit']:.0f} s)"
    return (
        f"{head} {r['ate_mean']:.4f} | {ratio} | {r['precision']:.4f} ({r['precision_min']:.4f}) | "
        f"{r['recall']:.4f} ({r['recall_min']:.4f}) | {r['seconds']:.2f} |"
    )


def _isam_rows(cells: Path) -> list[dict]:
    rows = [json.loads(p.read_text()) for p in sorted(cells.glob("isam_*.json"))]
    rows.sort(key=lambda r: (r["graph"], _kind_order(r["kind"]), r["outliers"], r["seed"], r["kernel"]))
    return rows


def _isam_kernel_lines(rows: list[dict]) -> list[str]:
    """The table of the iSAM2 cells, one row each (none when there are none)."""
    if not rows:
        return []
    lines = [
        "## iSAM2 with each kernel",
        "",
        "| graph | kind | outliers | seed | kernel | ATE [m] | P | R | step median [ms] | step max [ms] "
        "| total [s] |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        head = f"| {r['graph']} | {r['kind']} | {r['outliers']} | {r['seed']} | {r['kernel']} |"
        if r.get("timed_out"):
            lines.append(f"{head} timed out (> {r['limit']:.0f} s) | | | | | |")
            continue
        lines.append(
            f"{head} {r['ate']:.4f} | {r['precision']:.4f} | {r['recall']:.4f} | {r['step_median_ms']:.2f} | "
            f"{r['step_max_ms']:.0f} | {r['seconds']:.1f} |"
        )
    return lines + [""]


def _against_batch_lines(rows: list[dict], cells: Path) -> list[str]:
    """Each finished iSAM2 cell beside the batch cell of the same graph, outliers, seed and option.

    Difference: of the ATE, relative to the batch ATE (in metres where the graph has no truth, its
    ATE being measured against the clean solve); final error: relative difference of the graph
    error at the two solutions; position gap: the largest distance between the two solves'
    positions [m] (known when both ran in one sweep).
    """
    clean = {p.name[: -len("_clean.json")]: json.loads(p.read_text()) for p in cells.glob("*_clean.json")}
    lines = []
    for r in rows:
        batch = read_json(
            cells / f"cell_{r['graph']}_{r['kind']}_{r['outliers']}_{r['seed']}_{r['kernel']}.json"
        )
        if r.get("timed_out") or batch is None or batch.get("timed_out"):
            continue
        if clean.get(r["graph"], {}).get("has_truth"):
            difference = f"{100 * abs(r['ate'] - batch['ate']) / batch['ate']:.3g} %"
        else:
            difference = f"{abs(r['ate'] - batch['ate']):.4f} m"
        final = ""
        if "final_error" in r and "final_error" in batch:
            final = f"{abs(r['final_error'] - batch['final_error']) / batch['final_error']:.2e}"
        gap = f"{r['position_gap_max_m']:.4f}" if "position_gap_max_m" in r else ""
        where = f"| {r['graph']} | {r['kind']} | {r['outliers']} | {r['seed']} | {r['kernel']} |"
        scores = f"{batch['ate']:.4f} | {r['ate']:.4f} | {difference} | {final} | {gap} |"
        steps = f"{r['step_median_ms']:.2f} | {r['step_max_ms']:.0f}"
        times = f"{steps} | {r['seconds']:.1f} | {r['total_seconds']:.1f}"
        lines.append(
            f"{where} {scores} {r['precision']:.4f} | {r['recall']:.4f} | {times} | {batch['seconds']:.2f} |"
        )
    if not lines:
        return []
    return [
        "## iSAM2 against batch",
        "",
        "Each iSAM2 cell beside the batch solve of the same graph, wrong loops, seed and option. "
        "Difference: of the ATE (relative; in metres without truth); final error: relative "
        "difference of the graph error; gap: largest distance between the two solutions' "
        "positions [m]; steps: the node updates' total time, with the end: with the final "
        "updates and decisions; batch: the batch solve's time.",
        "",
        "| graph | kind | outliers | seed | option | batch ATE [m] | iSAM2 ATE [m] | difference "
        "| final error | gap [m] | P | R | step median [ms] | step max [ms] | steps [s] | with the end [s] "
        "| batch [s] |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *lines,
        "",
    ]


def markdown(table: list[dict], clean: dict, isam_lines: list[str] = ()) -> str:
    """The report: clean solves, per-kind overviews and full tables, then ``isam_lines`` (the iSAM2
    sections)."""
    lines = [
        "# Robust back-end benchmark",
        "",
        "ATE: rigid-aligned position RMSE [m] vs ground truth (intel: vs its outlier-free "
        "least-squares solve); ratio: ATE / outlier-free least-squares ATE; P / R: precision / "
        "recall of loop acceptance, mean (min) over seeds; time: solve seconds incl. PCM. A cell "
        "that ran past the time limit is listed as timed out and left out of the means.",
        "",
    ]
    for graph in sorted(clean):
        c = clean[graph]
        lines.append(
            f"- {graph}: outlier-free least-squares ATE {c['ate']:.4f} m "
            f"({'vs truth' if c['has_truth'] else 'reference itself'}), {c['seconds']:.2f} s"
        )
    lines.append("")
    kinds = sorted({r["kind"] for r in table}, key=_kind_order)
    for kind in kinds:
        rows = [r for r in table if r["kind"] == kind]
        lines += [
            f"## {kind} outliers: overview",
            "",
            "Each cell: ATE ratio (ATE [m] against the clean solve where there is no truth) · "
            "precision · recall, means over the seeds run (the full table below gives the seed "
            "counts, minima and times).",
            "",
        ]
        for graph in sorted({r["graph"] for r in rows}):
            lines += _overview([r for r in rows if r["graph"] == graph], graph)
    for kind in kinds:
        lines += [
            f"## {kind} outliers: every cell",
            "",
            "| graph | option | outliers | seeds | ATE [m] | ratio | P (min) | R (min) | time [s] |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        lines += [_full_row(r) for r in table if r["kind"] == kind]
        lines.append("")
    lines += isam_lines
    return "\n".join(lines) + "\n"


def worst_case_table(cells: Path, option: str) -> str:
    """One option's cells per graph, kind and level: mean and worst over the seeds, as markdown.

    Worst: the largest ATE ratio (ATE [m] against the clean solve without truth), the smallest
    precision and recall, the longest time; timed-out cells are counted apart.
    """
    every = [json.loads(p.read_text()) for p in sorted(cells.glob(f"cell_*_{option}.json"))]
    every = [r for r in every if r["option"] == option]
    clean = {p.name[: -len("_clean.json")]: json.loads(p.read_text()) for p in cells.glob("*_clean.json")}
    groups: dict[tuple, list[dict]] = {}
    for r in every:
        groups.setdefault((r["graph"], _kind_order(r["kind"]), r["kind"], r["outliers"]), []).append(r)
    lines = [
        "| graph | kind | wrong loops | seeds | ATE ratio mean (worst) | P mean (min) | R mean (min) "
        "| time [s] mean (max) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for (graph, _, kind, level), rs in sorted(groups.items()):
        done = [r for r in rs if not r.get("timed_out")]
        late = len(rs) - len(done)
        head = f"| {graph} | {kind} | {level} | {len(done)}{f' (+{late} timed out)' if late else ''} |"
        if not done:
            lines.append(f"{head} | | | |")
            continue
        ate = np.array([r["ate"] for r in done])
        if clean.get(graph, {}).get("has_truth"):
            ratio = ate / clean[graph]["ate"]
            accuracy = f"{ratio.mean():.3f} ({ratio.max():.3f})"
        else:
            accuracy = f"{ate.mean():.4f} m ({ate.max():.4f} m)"
        p, rc, t = (np.array([r[k] for r in done]) for k in ("precision", "recall", "seconds"))
        lines.append(
            f"{head} {accuracy} | {p.mean():.4f} ({p.min():.4f}) | {rc.mean():.4f} ({rc.min():.4f}) | "
            f"{t.mean():.1f} ({t.max():.1f}) |"
        )
    return "\n".join(lines) + "\n"


def _plot(table: list[dict], path: Path) -> None:
    """ATE, precision, recall and time against the number of outliers, one column per graph."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    graphs = sorted({r["graph"] for r in table})
    fig, axes = plt.subplots(4, len(graphs), figsize=(4 * len(graphs), 13), squeeze=False)
    table = [r for r in table if r["seeds"]]
    for col, graph in enumerate(graphs):
        rows = [r for r in table if r["graph"] == graph]
        for option in sorted({r["option"] for r in rows}, key=_order):
            rs = sorted((r for r in rows if r["option"] == option), key=lambda r: r["outliers"])
            x = [max(r["outliers"], 1) for r in rs]
            style = "--" if option.startswith("pcm+") else "-"
            # ATE ratio to the clean solve; without truth the ATE [m] against the clean solve
            ate = [r["ate_mean"] if r["ate_ratio"] is None else r["ate_ratio"] for r in rs]
            base = option.removeprefix("pcm+")  # one colour per base option; pcm+ dashed
            kw = {"marker": ".", "color": plt.cm.tab10(_order(base) % 10)}
            axes[0, col].plot(x, ate, style, label=option, **kw)
            axes[1, col].plot(x, [r["precision"] for r in rs], style, **kw)
            axes[2, col].plot(x, [r["recall"] for r in rs], style, **kw)
            axes[3, col].plot(x, [r["seconds"] for r in rs], style, **kw)
        axes[0, col].set_title(graph)
        for row, label in enumerate(("ATE / clean", "precision", "recall", "seconds")):
            axes[row, col].set_xscale("log")
            axes[row, col].set_ylabel(label)
            axes[row, col].grid(alpha=0.3)
        if all(r["ate_ratio"] is None for r in rows):  # ATE against the clean solve starts at 0
            axes[0, col].set_yscale("symlog", linthresh=1e-3)
            axes[0, col].set_ylim(bottom=0.0)
            axes[0, col].set_ylabel("ATE vs clean solve [m]")
        else:
            axes[0, col].set_yscale("log")
        axes[3, col].set_yscale("log")
        axes[3, col].set_xlabel("added outliers (0 plotted at 1)")
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(out: Path, plot: bool) -> None:
    """Rewrite ``bench_robust.md`` / ``.json`` in ``out`` from ``out/cells`` (and the PNGs with ``plot``)."""
    table, clean = summary(out / "cells")
    isam = _isam_rows(out / "cells")
    lines = _isam_kernel_lines(isam) + _against_batch_lines(isam, out / "cells")
    atomic_write_text(out / "bench_robust.md", markdown(table, clean, lines))
    write_json(out / "bench_robust.json", {"table": table, "clean": clean, "isam": isam})
    for kind in OUTLIER_KINDS if plot else ():
        rows = [r for r in table if r["kind"] == kind]
        if rows:  # bench_robust.png for random outliers, bench_robust_<kind>.png for the others
            _plot(rows, out / ("bench_robust.png" if kind == "random" else f"bench_robust_{kind}.png"))
