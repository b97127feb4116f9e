"""The benchmarks' own tables from a sweep's records (``[sweep] report = "robust"`` or ``"loops"``).

Each turns the records into the rows its benchmark's report code reads and calls that code, so
that a grid run by ``loopgraph sweep`` and one run by its script give the same page:

- ``"robust"`` (``scripts/sweeps/robust.toml``, ``scripts/bench_robust.py``): every ``optimize``
  record becomes a cell of ``robust_report`` in ``OUT/robust/cells`` (``robust_rows``: a batch
  solve ``cell_<graph>_<kind>_<level>_<seed>_<option>.json``, an incremental one
  (``backend.incremental = true``) ``isam_...``; timed-out ones as ``timed_out``), with each
  graph's outlier-free reference (``robust_cells.clean_reference``); ``robust_report.report``
  writes ``OUT/robust/bench_robust.md`` / ``.json`` / ``.png``. The folder gathers the cells of
  every sweep run into ``OUT``, so that runs of different graphs or options make one page. An
  incremental cell whose batch twin (same graph, outliers, seed and option) is among the
  records also gets the largest distance between the two solves' positions [m].
- ``"loops"`` (``scripts/sweeps/loops.toml``): every ``detect`` record becomes a row of
  ``loop_report`` (datasets named as in ``loop_report.DATASETS``; a failed cell shows its
  error), iBoW-LCD's published rows are added when the data root holds them, and
  ``loop_report.markdown`` writes ``OUT/loops.md``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from loopgraph.frontend.atomic import atomic_write_text

__all__ = [
    "robust_row",
    "robust_rows",
    "robust_cell_name",
    "loop_rows",
    "loops_page",
    "write_benchmark_report",
]


def _incremental(record: dict[str, Any]) -> bool:
    return bool(record["job"]["backend"].get("incremental"))


def robust_cell_name(row: dict[str, Any]) -> str:
    """File name of a ``robust_rows`` row: ``cell_`` (batch) or ``isam_`` (incremental) ``<graph>_<kind>_
    <level>_<seed>_<option>.json``."""
    prefix = "isam" if row.get("incremental") else "cell"
    return f"{prefix}_{row['graph']}_{row['kind']}_{row['outliers']}_{row['seed']}_{row['option']}.json"


def robust_row(record: dict[str, Any]) -> dict[str, Any] | None:
    """The ``robust_report`` cell of a finished or timed-out ``optimize`` record (None for a failed one).

    Batch and incremental cells have ``graph``, ``outliers``, ``seed``, ``kind``, ``option``
    and ``ate``, ``precision``, ``recall``, ``seconds``, ``final_error``; batch ones also
    ``iterations``, ``accepted``, ``loops``; incremental ones ``incremental``, ``kernel`` (the
    option), ``step_median_ms``, ``step_max_ms`` and ``total_seconds`` (``seconds`` is then the
    node updates' total, ``total_seconds`` with the final updates and decisions).
    """
    job, m = record["job"], record["metrics"]
    incremental = _incremental(record)
    where = {
        "graph": job["graph"]["name"],
        "outliers": job["outliers"]["count"],
        "seed": job["outliers"]["seed"],
        "kind": job["outliers"]["kind"],
        "option": record["axes"].get("method") or m.get("robust") or job["backend"]["robust"],
    }
    if incremental:
        where.update(incremental=True, kernel=where["option"])
    if record["status"] == "timed out":
        return {**where, "timed_out": True, "limit": record["time_limit"]}
    if record["status"] != "ok":
        return None
    scores = {
        "ate": m["ate"],
        "precision": m["precision"],
        "recall": m["recall"],
        "final_error": m["final_error"],
    }
    if incremental:
        times = {"step_median_ms": m["step_median_ms"], "step_max_ms": m["step_max_ms"],
                 "seconds": m["steps_seconds"], "total_seconds": m["seconds"]}  # fmt: skip
    else:
        times = {"seconds": m["seconds"], "iterations": m["iterations"], "accepted": m["loops_accepted"],
                 "loops": m["loops"]}  # fmt: skip
    return {**where, **scores, **times}


def robust_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``robust_row`` of every record that has one."""
    return [row for row in map(robust_row, records) if row is not None]


def _positions(record: dict[str, Any], out: Path):
    """Positions ``(N, 2 or 3)`` [m] of a finished ``optimize`` cell's solve (its ``optimized.g2o``)."""
    from loopgraph.backend.g2o import read_g2o
    from loopgraph.eval.sweep.execute import RUN

    poses = read_g2o(out / "cells" / record["name"] / RUN / "optimized.g2o").poses
    return poses[:, :-1, -1]


def _position_gaps(out: Path, records: list[dict[str, Any]]) -> dict[str, float]:
    """Largest distance [m] between an incremental cell's positions and its batch twin's, by cell id."""
    import numpy as np

    def twin(record):  # what identifies a solve besides batch / incremental
        job = record["job"]
        backend = {k: v for k, v in job["backend"].items() if k != "incremental"}
        return json.dumps([job["graph"], job["outliers"], backend], sort_keys=True)

    ok = [r for r in records if r["status"] == "ok" and r["kind"] == "optimize"]
    batch = {twin(r): r for r in ok if not _incremental(r)}
    gaps = {}
    for record in ok:
        if _incremental(record) and twin(record) in batch:
            gap = _positions(record, out) - _positions(batch[twin(record)], out)
            gaps[record["id"]] = float(np.linalg.norm(gap, axis=1).max())
    return gaps


def _robust(out: Path, records: list[dict[str, Any]]) -> None:
    from loopgraph.eval.benchmarking.robust_cells import clean_reference, write_json
    from loopgraph.eval.benchmarking.robust_report import report
    from loopgraph.eval.sweep.jobs import benchmark_graph

    cells = out / "robust" / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    graphs = {r["job"]["graph"]["name"]: r["job"]["graph"] for r in records}
    for graph in graphs.values():
        clean_reference(benchmark_graph(graph), cells)
    gaps = _position_gaps(out, records)
    for record in records:
        if (row := robust_row(record)) is not None:
            if record["id"] in gaps:
                row["position_gap_max_m"] = gaps[record["id"]]
            write_json(cells / robust_cell_name(row), row)
    report(out / "robust", plot=True)


def loop_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The ``loop_report`` row of each ``detect`` record.

    A failed cell shows its error, except a method that needs a sensor the dataset lacks
    (``loop_report.NEEDS``: laser-bayes on Lip6's images): "n/a (needs scan)", as the table has
    always said.
    """
    from loopgraph.eval.benchmarking.loop_report import DATASETS, FIGURES, NEEDS, cell_status

    rows = []
    for record in records:
        method, dataset = (
            record["axes"].get("method") or record["metrics"].get("method"),
            record["axes"]["dataset"],
        )
        row = {"method": method, "dataset": dataset}
        if record["status"] != "ok":
            lacks = method in NEEDS and DATASETS.get(dataset, ("synthetic",))[0] != "synthetic"
            if lacks and record["status"] == "failed" and NEEDS[method] in (record["error"] or ""):
                rows.append({**row, "status": f"n/a (needs {NEEDS[method]})"})
            else:
                rows.append({**row, "status": f"{record['status']}: {record['error']}"})
            continue
        status = cell_status(method, dataset) if dataset in DATASETS else "ok"
        rows.append(
            {**row, "status": status, **{k: record["metrics"][k] for k in FIGURES if k in record["metrics"]}}
        )
    return rows


def loops_page(records: list[dict[str, Any]], command: str) -> str:
    """The loop benchmark's page of ``detect`` records, iBoW-LCD's published rows added when the data
    root holds them; ``command`` is what the page says measured it."""
    from loopgraph.eval.benchmarking.loop_report import IBOW_TRUTH, ibow_row, markdown
    from loopgraph.frontend.datasets.data_root import data_root

    rows = loop_rows(records)
    datasets = list(dict.fromkeys(r["dataset"] for r in rows))
    data = data_root()
    if (data / "lip6_outdoor" / "ibow_lcd_loops.txt").is_file():
        rows += [ibow_row(d, data) for d in datasets if d in IBOW_TRUTH]
    return markdown(rows, command, datasets)


def write_benchmark_report(name: str, spec_path: Path, out: Path, records: list[dict[str, Any]]) -> None:
    """Write the tables of benchmark ``name`` (``"robust"`` or ``"loops"``) into ``out``."""
    if name == "robust":
        _robust(out, records)
    elif name == "loops":
        atomic_write_text(out / "loops.md", loops_page(records, f"loopgraph sweep {spec_path} --out DIR"))
    else:
        raise ValueError(f"unknown benchmark report {name!r}")
