"""The benchmarks' own tables from a sweep's records (``[sweep] report = "robust"`` or ``"loops"``).

Each turns the records into the rows its benchmark's report code reads and calls that code, so
that a grid run by ``loopgraph sweep`` and one run by its script give the same page:

- ``"robust"`` (``scripts/sweeps/robust.toml``): every ``optimize`` record becomes a
  ``robust_cells`` cell (``cell_<graph>_<kind>_<level>_<seed>_<option>.json``, timed-out ones
  as ``timed_out``) in ``OUT/robust/cells``, with each graph's outlier-free reference
  (``robust_cells.clean_reference``); ``robust_report.report`` writes ``OUT/robust/
  bench_robust.md`` / ``.json`` / ``.png``.
- ``"loops"`` (``scripts/sweeps/loops.toml``): every ``detect`` record becomes a row of
  ``loop_report`` (datasets named as in ``loop_report.DATASETS``; a failed cell shows its
  error), iBoW-LCD's published rows are added when the data root holds them, and
  ``loop_report.markdown`` writes ``OUT/loops.md``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from loopgraph.frontend.atomic import atomic_write_text

__all__ = ["robust_rows", "loop_rows", "write_benchmark_report"]


def robust_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The ``robust_cells`` cell of each finished or timed-out ``optimize`` record."""
    rows = []
    for record in records:
        job, m = record["job"], record["metrics"]
        where = {
            "graph": job["graph"]["name"],
            "outliers": job["outliers"]["count"],
            "seed": job["outliers"]["seed"],
            "kind": job["outliers"]["kind"],
        }
        option = record["axes"].get("method") or m.get("robust")
        if record["status"] == "timed out":
            rows.append({**where, "option": option, "timed_out": True, "limit": record["time_limit"]})
        elif record["status"] == "ok":
            rows.append(
                {
                    **where,
                    "ate": m["ate"],
                    "precision": m["precision"],
                    "recall": m["recall"],
                    "option": option,
                    "seconds": m["seconds"],
                    "iterations": m["iterations"],
                    "accepted": m["loops_accepted"],
                    "loops": m["loops"],
                }  # fmt: skip
            )
    return rows


def _robust(out: Path, records: list[dict[str, Any]]) -> None:
    from loopgraph.eval.benchmarking.robust_cells import clean_reference, write_json
    from loopgraph.eval.benchmarking.robust_report import report
    from loopgraph.eval.sweep.jobs import benchmark_graph

    cells = out / "robust" / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    graphs = {r["job"]["graph"]["name"]: r["job"]["graph"] for r in records}
    for graph in graphs.values():
        clean_reference(benchmark_graph(graph), cells)
    for row in robust_rows(records):
        name = f"cell_{row['graph']}_{row['kind']}_{row['outliers']}_{row['seed']}_{row['option']}.json"
        write_json(cells / name, row)
    report(out / "robust", plot=True)


def loop_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The ``loop_report`` row of each ``detect`` record."""
    from loopgraph.eval.benchmarking.loop_report import DATASETS, FIGURES, cell_status

    rows = []
    for record in records:
        method, dataset = (
            record["axes"].get("method") or record["metrics"].get("method"),
            record["axes"]["dataset"],
        )
        row = {"method": method, "dataset": dataset}
        if record["status"] != "ok":
            rows.append({**row, "status": f"{record['status']}: {record['error']}"})
            continue
        status = cell_status(method, dataset) if dataset in DATASETS else "ok"
        rows.append(
            {**row, "status": status, **{k: record["metrics"][k] for k in FIGURES if k in record["metrics"]}}
        )
    return rows


def _loops(spec_path: Path, out: Path, records: list[dict[str, Any]]) -> None:
    from loopgraph.eval.benchmarking.loop_report import IBOW_TRUTH, ibow_row, markdown
    from loopgraph.frontend.datasets.data_root import data_root

    rows = loop_rows(records)
    datasets = list(dict.fromkeys(r["dataset"] for r in rows))
    data = data_root()
    if (data / "lip6_outdoor" / "ibow_lcd_loops.txt").is_file():
        rows += [ibow_row(d, data) for d in datasets if d in IBOW_TRUTH]
    atomic_write_text(out / "loops.md", markdown(rows, f"loopgraph sweep {spec_path} --out DIR", datasets))


def write_benchmark_report(name: str, spec_path: Path, out: Path, records: list[dict[str, Any]]) -> None:
    """Write the tables of benchmark ``name`` (``"robust"`` or ``"loops"``) into ``out``."""
    if name == "robust":
        _robust(out, records)
    elif name == "loops":
        _loops(spec_path, out, records)
    else:
        raise ValueError(f"unknown benchmark report {name!r}")
