"""A sweep's one table: ``results.csv``, ``report.md`` with per-axis tables and means over seeds, plots.

``results.csv`` has one row per cell: ``cell`` (its id), ``status``, ``error``, the swept values
(one column per axis: ``dataset``, ``method``, the grid's dotted keys, ``seed``), ``cell_seconds``
(the cell's wall time [s]) and every scalar figure of the cell's metrics under its own name (a
figure named like an axis gets a ``metrics.`` prefix; lists are joined with ``; ``).

``report.md``: the cells' status, one table of the headline figures averaged over seeds per
configuration, one table per swept axis (the figures averaged over every other axis), the
failed cells with their error. One PNG per swept axis (``plot_<axis>.png``): the headline
figures' means against the axis's values, one bar group each.
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.frontend.atomic import atomic_write, atomic_write_text

__all__ = ["HEADLINE", "result_rows", "results_csv", "markdown", "write_report"]

HEADLINE = {
    "process": (
        "ate_rmse_optimized",
        "ate_ratio",
        "loop_precision",
        "loop_recall",
        "loops_accepted",
        "seconds",
    ),
    "detect": ("recall_at_100_precision", "pr_auc", "average_precision", "ms_per_frame_mean"),
    "optimize": ("ate", "precision", "recall", "loops_accepted", "seconds"),
}
"""The figures ``report.md`` and the plots show, per job kind (``results.csv`` has them all)."""
FIXED = ("cell", "status", "error")


def _scalar(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return "; ".join(str(v) for v in value)
    return value


def result_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One flat row per record: ``results.csv``'s columns (see the module docstring)."""
    rows = []
    for record in records:
        row: dict[str, Any] = {
            "cell": record["id"],
            "status": record["status"],
            "error": record["error"] or "",
        }
        row.update(record["axes"])
        row["cell_seconds"] = record.get("cell_seconds")
        for key, value in record["metrics"].items():
            if isinstance(value, dict):
                continue
            row[f"metrics.{key}" if key in row else key] = _scalar(value)
        rows.append(row)
    return rows


def results_csv(rows: list[dict[str, Any]]) -> str:
    """CSV text of ``rows``: the union of their columns, in order of first appearance."""
    columns = list(dict.fromkeys(key for row in rows for key in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    return buffer.getvalue()


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def _mean(rows: list[dict], key: str) -> tuple[float | None, int]:
    """Mean of a figure over the rows that have it, and how many do."""
    values = [v for v in (_number(r.get(key)) for r in rows) if v is not None]
    return (float(np.mean(values)) if values else None), len(values)


def _fmt(value: float | None) -> str:
    if value is None:
        return "—"
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.3e}"


def _headline(kind: str, rows: list[dict]) -> list[str]:
    present = {k for r in rows for k, v in r.items() if _number(v) is not None}
    return [k for k in HEADLINE.get(kind, ()) if k in present]


def _group_table(rows: list[dict], by: list[str], figures: list[str], count: str) -> list[str]:
    """Markdown rows of the figures' means per distinct value of the ``by`` columns."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in by), []).append(r)
    lines = [
        "| " + " | ".join([*by, count, *figures]) + " |",
        "|" + "---|" * len(by) + "---:|" * (1 + len(figures)),
    ]
    for key, members in groups.items():
        means = [_fmt(_mean(members, f)[0]) for f in figures]
        lines.append("| " + " | ".join([*(str(v) for v in key), str(len(members)), *means]) + " |")
    return lines + [""]


def markdown(kind: str, spec_path: Path, rows: list[dict], axes: list[str]) -> str:
    """``report.md``: status, means over seeds, one table per swept axis, failures."""
    ok = [r for r in rows if r["status"] == "ok"]
    figures = _headline(kind, ok)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "timed out")}
    lines = [
        f"# Sweep `{spec_path}` ({kind})",
        "",
        f"{len(rows)} cells: {counts['ok']} ok, {counts['failed']} failed, {counts['timed out']} timed out. "
        "Figures are means over the cells that finished; every cell's figures are in `results.csv`.",
        "",
    ]
    swept = [a for a in axes if len({r.get(a) for r in rows}) > 1]
    others = [a for a in axes if a != "seed"]
    if ok and figures:
        lines += ["## Means over seeds" if "seed" in axes else "## Every configuration", ""]
        lines += _group_table(ok, others, figures, "seeds" if "seed" in axes else "cells")
        for axis in swept:
            if axis == "seed":
                continue
            lines += [f"## By `{axis}`", "", "Means over every other axis.", ""]
            lines += _group_table(ok, [axis], figures, "cells")
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        lines += ["## Failed or timed out", "", "| " + " | ".join(axes) + " | status | error |"]
        lines.append("|" + "---|" * (len(axes) + 2))
        for r in bad:
            lines.append(
                "| " + " | ".join(str(r.get(a)) for a in axes) + f" | {r['status']} | {r['error']} |"
            )
        lines.append("")
    return "\n".join(lines)


def _plot(kind: str, rows: list[dict], axis: str, path: Path) -> None:
    """The headline figures' means (and standard deviations) against one axis's values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = _headline(kind, rows)
    values = list(dict.fromkeys(r.get(axis) for r in rows))
    fig, axes = plt.subplots(1, len(figures), figsize=(3.2 * len(figures), 3.2), squeeze=False)
    for ax, figure in zip(axes[0], figures, strict=True):
        series = [[_number(r.get(figure)) for r in rows if r.get(axis) == v] for v in values]
        series = [[x for x in s if x is not None] for s in series]
        means = [np.mean(s) if s else np.nan for s in series]
        spread = [np.std(s) if s else 0.0 for s in series]
        ax.bar(range(len(values)), means, yerr=spread, color="tab:blue", alpha=0.8, capsize=3)
        ax.set_xticks(range(len(values)), [str(v) for v in values], rotation=30, fontsize=8)
        ax.set_title(figure, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"mean ± std over the other axes, by {axis}", fontsize=9)
    fig.tight_layout()
    with atomic_write(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=100)
    plt.close(fig)


def write_report(spec, out: Path, records: list[dict[str, Any]]) -> None:
    """Write ``results.csv``, ``report.md`` and the plots of a sweep's records into ``out``.

    Also the benchmark tables the spec asks for (``sweep.report``, ``eval.sweep.benchmark_reports``).
    """
    rows = result_rows(records)
    axes = list(dict.fromkeys(k for record in records for k in record["axes"]))
    atomic_write_text(out / "results.csv", results_csv(rows))
    atomic_write_text(out / "report.md", markdown(spec.kind, spec.path, rows, axes))
    ok = [r for r in rows if r["status"] == "ok"]
    for axis in axes:
        if axis != "seed" and len({r.get(axis) for r in ok}) > 1 and _headline(spec.kind, ok):
            _plot(spec.kind, ok, axis, out / f"plot_{re.sub(r'[^A-Za-z0-9_.-]', '_', axis)}.png")
    if spec.report is not None:
        from loopgraph.eval.sweep.benchmark_reports import write_benchmark_report

        write_benchmark_report(spec.report, spec.path, out, records)
