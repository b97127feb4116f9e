"""Run a sweep's cells: on Dask distributed (a local cluster or an existing one), or in this process.

``run_sweep`` expands the spec, skips the cells whose folder is finished (same identity: same
effective configuration and code version), runs the others as one Dask task each, and writes
the report (``eval.sweep.report``) from every cell's record.

- No ``scheduler``: a ``LocalCluster`` of ``workers`` processes (default: the machine's cores),
  one thread each, one BLAS thread each (``local_cluster``).
- ``scheduler="tcp://HOST:8786"``: an existing cluster (``dask scheduler``, ``dask worker
  ADDR``); its workers must have this loopgraph installed (their code version is checked
  against this process's) and see ``OUT`` and the datasets at the same paths.
- ``serial``: every cell in this process, in order (for debugging; same cell code).

A worker that dies mid-cell loses nothing: the scheduler gives its task to another worker,
whose attempt writes the cell's folder from scratch (the dead one left only a hidden staged
folder). A task Dask itself gives up on (a cell that killed several workers) is reported as
failed without a folder, so the next run tries it again.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from loopgraph.eval.sweep.cells import Cell, code_version, expand_cells
from loopgraph.eval.sweep.execute import cell_record, one_line, read_record, run_cell
from loopgraph.eval.sweep.spec import SweepSpec
from loopgraph.frontend.atomic import remove_tree

__all__ = ["BLAS_ENV", "SweepResult", "CellProgress", "local_cluster", "run_sweep", "pending_cells"]

BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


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
    with dask.config.set({"distributed.nanny.pre-spawn-environ": BLAS_ENV}):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: 8787 may be taken by another cluster
            silence_logs=logging.ERROR,
            env=BLAS_ENV,
        )


def _run_on_dask(cells, folder, time_limit, retry_failed, scheduler, workers, on_record) -> dict[str, dict]:
    from distributed import Client, as_completed

    _quiet_dask_logs()
    cluster = local_cluster(workers) if scheduler is None else None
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
                run_cell, cell, str(folder), time_limit, retry_failed, key=f"cell-{cell.id}", pure=False
            ): cell
            for cell in cells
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
        if cluster is not None:
            cluster.close()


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
    report: bool = True,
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
    report : bool
        Write ``results.csv``, ``report.md`` and the plots at the end.
    """
    start = time.perf_counter()
    out = Path(out)
    cells = expand_cells(spec)
    folder = out / "cells"
    folder.mkdir(parents=True, exist_ok=True)
    _remove_staged(folder)
    pending = pending_cells(cells, folder, retry_failed)
    limit = time_limit if time_limit is not None else spec.time_limit
    notify = on_record or (lambda record: None)
    if not pending:
        fresh: dict[str, dict] = {}
    elif serial:
        fresh = {}
        for cell in pending:
            fresh[cell.id] = run_cell(cell, folder, limit, retry_failed)
            notify(fresh[cell.id])
    else:
        fresh = _run_on_dask(pending, folder, limit, retry_failed, scheduler, workers, notify)
    records = [fresh.get(c.id) or read_record(folder / c.name) for c in cells]
    result = SweepResult(cells, records, len(pending), time.perf_counter() - start)
    if report:
        from loopgraph.eval.sweep.report import write_report

        write_report(spec, out, result.records)
    return result
