"""Run a sweep's cells: on Dask distributed (a local cluster or an existing one), or in this process.

``run_sweep`` expands the spec, skips the cells whose folder is finished (same identity: same
effective configuration and code version), runs the others as one Dask task each, and writes
the report (``eval.sweep.report``) from every cell's record.

- No ``scheduler``: a ``LocalCluster`` of ``workers`` processes (default: the machine's cores),
  one thread each, one BLAS thread each (``local_cluster``). It starts, and its workers import
  the cell code (``eval.sweep.preload``), while this process expands the spec.
- ``scheduler="tcp://HOST:8786"``: an existing cluster (``dask scheduler``, ``dask worker
  ADDR``); its workers must have this loopgraph installed (their code version is checked
  against this process's) and see ``OUT`` and the datasets at the same paths.
- ``serial``: every cell in this process, in order (for debugging; same cell code).

Order: the cells are submitted longest expected first, so that no long cell is left to run
alone at the end (``submission_order``). What a cell is expected to take comes from earlier
records of cells with the same axes (``history``: by default the sweep folder itself, where the
records of a run with other code or settings stay; or any other sweep folder); cells without
one go first, in the spec's order.

A worker that dies mid-cell loses nothing: the scheduler gives its task to another worker,
whose attempt writes the cell's folder from scratch (the dead one left only a hidden staged
folder). A task Dask itself gives up on (a cell that killed several workers) is reported as
failed without a folder, so the next run tries it again.
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from loopgraph.eval.sweep.cells import Cell, code_version, expand_cells
from loopgraph.eval.sweep.execute import cell_record, one_line, read_record, run_cell
from loopgraph.eval.sweep.spec import SweepSpec
from loopgraph.frontend.atomic import remove_tree

__all__ = [
    "BLAS_ENV",
    "SweepResult",
    "CellProgress",
    "local_cluster",
    "run_sweep",
    "pending_cells",
    "expected_seconds",
    "submission_order",
]

BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
PRELOAD = "loopgraph.eval.sweep.preload"
"""The module each local worker imports as it starts: the cell code."""


@dataclass(frozen=True)
class SweepResult:
    """What ``run_sweep`` returns.

    Attributes
    ----------
    cells : list of Cell
        Every cell of the spec, in expansion order.
    records : list of dict
        Their records, same order (``eval.sweep.execute``'s ``result.json``).
    ran : int
        Cells run by this call (the others were done before).
    seconds : float
        Wall time of the call [s].
    """

    cells: list[Cell]
    records: list[dict[str, Any]]
    ran: int
    seconds: float


class CellProgress:
    """A progress line of cells done, failed and timed out; in place on a terminal, else every tenth."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 30) -> None:
        self.total, self.width = max(total, 1), width
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.failed = 0
        self.timed_out = 0
        self._start = time.perf_counter()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._tenth = -1

    def __call__(self, record: dict[str, Any]) -> None:
        """Count one finished cell and redraw."""
        self.done += 1
        self.failed += record["status"] == "failed"
        self.timed_out += record["status"] == "timed out"
        filled = int(round(self.width * self.done / self.total))
        line = (
            f"[{'#' * filled}{'-' * (self.width - filled)}] {self.done}/{self.total} cells  "
            f"{self.failed} failed  {self.timed_out} timed out  {time.perf_counter() - self._start:.0f} s"
        )
        if self._tty:
            self.stream.write("\r" + line + ("\n" if self.done >= self.total else ""))
        elif (tenth := 10 * self.done // self.total) != self._tenth:
            self._tenth = tenth
            self.stream.write(line + "\n")
        self.stream.flush()


def pending_cells(cells: list[Cell], folder: Path, retry_failed: bool = False) -> list[Cell]:
    """Cells without a finished folder in ``folder`` (or whose record failed, with ``retry_failed``)."""
    pending = []
    for cell in cells:
        record = read_record(folder / cell.name)
        if record is None or (retry_failed and record["status"] != "ok"):
            pending.append(cell)
    return pending


def _remove_staged(folder: Path) -> None:
    """Hidden folders that killed attempts left (``staged_folder``'s ``.NAME.ID.part``)."""
    for stale in folder.glob(".*.part"):
        remove_tree(stale)


def _lost(cell: Cell, exc: BaseException) -> dict[str, Any]:
    """The record of a task Dask gave up on (not written: the next run tries the cell again)."""
    return {**cell_record(cell, "failed", error=one_line(exc)), "cell_seconds": None, "time_limit": None}


def _quiet_dask_logs() -> None:
    """The scheduler of a local cluster lives in this process: its INFO lines are noise here."""
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name.startswith("distributed"):
            logging.getLogger(name).setLevel(logging.WARNING)


def local_cluster(workers: int | None = None):
    """A ``LocalCluster`` of ``workers`` processes (default: the cores), one thread and one BLAS thread each.

    Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (glibc then hands freed
    memory back to the system at once); measured here, that made a ``process`` cell cost 1.5 x
    the CPU time it costs in a plain process (0.63 s against 0.41 s on a 40-frame world), so
    the workers get only the BLAS settings.
    """
    import dask
    from distributed import LocalCluster

    _quiet_dask_logs()
    settings = {"distributed.nanny.pre-spawn-environ": BLAS_ENV, "distributed.worker.preload": [PRELOAD]}
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: 8787 may be taken by another cluster
            silence_logs=logging.ERROR,
            env=BLAS_ENV,
        )


def _axes_key(kind: str, axes: dict[str, Any]) -> str:
    return json.dumps([kind, axes], sort_keys=True, default=str)


def expected_seconds(cells: list[Cell], history: Path) -> dict[str, float]:
    """What each cell is expected to take [s], by id, from the records in ``history/cells``.

    A record counts for a cell when it has the cell's kind and axes (another code version or
    shared setting may have run it): its ``cell_seconds``, or its time limit when it timed out;
    the longest such. Cells without one are left out.
    """
    wanted = {_axes_key(c.kind, c.axes) for c in cells}
    known: dict[str, float] = {}
    for folder in (history / "cells").iterdir() if (history / "cells").is_dir() else ():
        record = read_record(folder) if not folder.name.startswith(".") else None
        if record is None or _axes_key(record["kind"], record["axes"]) not in wanted:
            continue
        seconds = record.get("time_limit") if record["status"] == "timed out" else record.get("cell_seconds")
        if seconds is not None:
            key = _axes_key(record["kind"], record["axes"])
            known[key] = max(known.get(key, 0.0), float(seconds))
    return {c.id: known[k] for c in cells if (k := _axes_key(c.kind, c.axes)) in known}


def submission_order(cells: list[Cell], expected: dict[str, float]) -> list[Cell]:
    """Cells without an expected time first (spec order), then the others longest first."""
    unknown = [c for c in cells if c.id not in expected]
    known = sorted((c for c in cells if c.id in expected), key=lambda c: -expected[c.id])
    return unknown + known


def _run_on_dask(cells, folder, time_limit, retry_failed, scheduler, cluster, on_record) -> dict[str, dict]:
    """Run ``cells`` (in submission order) on ``cluster`` or the scheduler at ``scheduler``."""
    from distributed import Client, as_completed

    _quiet_dask_logs()
    client = Client(cluster if cluster is not None else scheduler)
    try:
        versions = set(client.run(code_version).values())
        if versions - {code_version()}:
            raise ValueError(
                f"the cluster's workers run loopgraph {', '.join(sorted(versions))}, this process "
                f"{code_version()}: install the same code on every worker"
            )
        futures = {
            client.submit(
                run_cell,
                cell,
                str(folder),
                time_limit,
                retry_failed,
                key=f"cell-{cell.id}",
                pure=False,
                priority=len(cells) - rank,  # Dask runs higher priorities first
            ): cell
            for rank, cell in enumerate(cells)
        }
        records = {}
        for future in as_completed(futures):
            cell = futures[future]
            try:
                record = future.result()
            except Exception as exc:  # KilledWorker and the like: Dask gave up on the task
                record = _lost(cell, exc)
            records[cell.id] = record
            on_record(record)
        return records
    finally:
        client.close()


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    retry_failed: bool = False,
    time_limit: float | None = None,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    report: bool = True,
    history: str | Path | None = None,
) -> SweepResult:
    """Run (or resume) a sweep into ``out``; see the module docstring.

    Parameters
    ----------
    spec : SweepSpec
    out : path
        The sweep folder: ``cells/`` (one folder per cell), ``results.csv``, ``report.md``, plots.
    scheduler : str, optional
        Address of an existing Dask scheduler; default a local cluster.
    workers : int, optional
        Local cluster's worker processes; default the machine's cores.
    serial : bool
        Run every cell in this process instead.
    retry_failed : bool
        Run failed and timed-out cells again.
    time_limit : float, optional
        Seconds per cell [s]; default the spec's ``time_limit``.
    on_record : callable, optional
        Called with each record as its cell finishes (a progress bar).
    on_start : callable, optional
        Called with the number of cells and of those to run, before any runs.
    report : bool
        Write ``results.csv``, ``report.md`` and the plots at the end.
    history : path, optional
        Sweep folder whose records say how long the cells take (``expected_seconds``); default
        ``out``.
    """
    start = time.perf_counter()
    out = Path(out)
    # the local cluster starts (its workers importing the cell code) while the spec is expanded
    cluster = None
    if not serial and not scheduler:
        starter = ThreadPoolExecutor(1, thread_name_prefix="local-cluster")
        cluster = starter.submit(local_cluster, workers)
        starter.shutdown(wait=False)  # the start goes on; ``cluster.result()`` waits for it
    try:
        cells = expand_cells(spec)
        folder = out / "cells"
        folder.mkdir(parents=True, exist_ok=True)
        _remove_staged(folder)
        pending = pending_cells(cells, folder, retry_failed)
        (on_start or (lambda total, to_run: None))(len(cells), len(pending))
        limit = time_limit if time_limit is not None else spec.time_limit
        notify = on_record or (lambda record: None)
        fresh: dict[str, dict] = {}
        if pending and serial:
            for cell in pending:
                fresh[cell.id] = run_cell(cell, folder, limit, retry_failed)
                notify(fresh[cell.id])
        elif pending:
            order = submission_order(pending, expected_seconds(pending, Path(history or out)))
            local = cluster.result() if cluster is not None else None
            fresh = _run_on_dask(order, folder, limit, retry_failed, scheduler, local, notify)
    finally:
        if cluster is not None:
            with contextlib.suppress(Exception):  # a cluster that failed to start raised above if needed
                cluster.result().close()
    records = [fresh.get(c.id) or read_record(folder / c.name) for c in cells]
    result = SweepResult(cells, records, len(pending), time.perf_counter() - start)
    if report:
        from loopgraph.eval.sweep.report import write_report

        write_report(spec, out, result.records)
    return result
