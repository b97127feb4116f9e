"""One cell run: its folder written atomically, a result record, its time limit.

A cell's folder ``OUT/cells/<name>/`` holds ``run/`` (the job's run folder, as its single
command writes it), ``result.json`` (the record: the cell's axes, ``status`` ``"ok"``,
``"failed"`` or ``"timed out"``, the one-line ``error``, the ``metrics``, the cell's wall
time ``cell_seconds`` [s] and the ``time_limit`` it ran under) and, after a failure,
``error.txt`` (the traceback). The folder is staged beside its final place and renamed when
complete (``frontend.atomic.staged_folder``), so a folder that exists is a finished cell and a
killed worker leaves only a hidden ``.*.part`` folder, which is never read (the runner removes
it). Should two attempts at one cell overlap (a worker presumed dead finishes after all), each
folder is complete and the later replaces the earlier as a whole; an attempt that finds the
cell done when it starts returns that record.

Time limit: with ``time_limit`` the cell runs in a child process (``python -m
loopgraph.eval.sweep.execute``) that is killed when the limit passes; the record says
``timed out (> N s)``. A Dask worker cannot stop a task running in its own threads, so this is
the one way to bound a cell on any worker. The child ends itself when the process that started
it dies (it watches its parent's id), so a killed worker leaves no cell running. Without a
limit the cell runs in the calling process (the worker, or the driver with ``--serial``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from loopgraph.eval.config_io import json_text
from loopgraph.eval.sweep.cells import Cell
from loopgraph.frontend.atomic import atomic_write_text, remove_tree, staged_folder
from loopgraph.frontend.errors import DataError

__all__ = ["RECORD", "RUN", "read_record", "cell_record", "run_cell", "one_line"]

RECORD = "result.json"
RUN = "run"


def read_record(folder: Path) -> dict[str, Any] | None:
    """The record of a finished cell folder; None when the cell has not finished."""
    path = Path(folder) / RECORD
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def one_line(exc: BaseException) -> str:
    """An exception as one line: its message (the project's errors name the file), else its type."""
    text = str(exc).strip().splitlines()
    if not text:
        return type(exc).__name__
    return text[0] if isinstance(exc, DataError | OSError) else f"{type(exc).__name__}: {text[0]}"


def cell_record(cell: Cell, status: str, metrics: dict | None = None, error: str | None = None) -> dict:
    """A cell's record without its timing (``cell_seconds``, ``time_limit``: ``run_cell`` adds them)."""
    return {"id": cell.id, "name": cell.name, "kind": cell.kind, "axes": cell.axes, "status": status,
            "error": error, "metrics": metrics or {}, "job": cell.job}  # fmt: skip


def _run_here(cell: Cell, stage: Path, reference: Path) -> dict[str, Any]:
    """Run the job in this process into ``stage``; its record (failures caught and recorded)."""
    from loopgraph.eval.sweep.jobs import run_job

    try:
        return cell_record(cell, "ok", run_job(cell.kind, cell.job, stage / RUN, reference))
    except Exception as exc:
        atomic_write_text(stage / "error.txt", traceback.format_exc())
        return cell_record(cell, "failed", error=one_line(exc))


def _clear(folder: Path) -> None:
    for child in folder.iterdir():
        remove_tree(child) if child.is_dir() else child.unlink()


def _run_child(cell: Cell, stage: Path, reference: Path, limit: float) -> dict[str, Any]:
    """Run the job in a child process killed after ``limit`` seconds; its record."""
    command = [
        sys.executable,
        "-m",
        "loopgraph.eval.sweep.execute",
        str(stage),
        str(reference),
        str(os.getpid()),
    ]
    child = subprocess.Popen(
        command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        _, err = child.communicate(json.dumps(dataclasses.asdict(cell)), timeout=limit)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        _clear(stage)
        return cell_record(cell, "timed out", error=f"timed out (> {limit:g} s)")
    record = read_record(stage)
    if record is None:
        last = (err or "").strip().splitlines()
        why = last[-1] if last else f"exit status {child.returncode}"
        return cell_record(cell, "failed", error=f"cell process died: {why}")
    return record


def run_cell(
    cell: Cell, cells: str | Path, time_limit: float | None = None, retry_failed: bool = False
) -> dict[str, Any]:
    """Run one cell into ``cells/<cell.name>`` unless it is done; return its record.

    Parameters
    ----------
    cell : Cell
    cells : path
        The sweep's cell folder (``OUT/cells``); outlier-free reference solves go to
        ``OUT/reference``.
    time_limit : float, optional
        Seconds the cell may run [s] (then in a child process); None: no limit, in this process.
    retry_failed : bool
        Run a cell again whose record says it failed or timed out (it replaces that record).
    """
    folder = Path(cells) / cell.name
    reference = Path(cells).parent / "reference"
    done = read_record(folder)
    if done is not None and (done["status"] == "ok" or not retry_failed):
        return done
    start = time.perf_counter()
    try:
        with staged_folder(folder, overwrite=done is not None) as stage:
            if time_limit is None:
                record = _run_here(cell, stage, reference)
            else:
                record = _run_child(cell, stage, reference, time_limit)
            record["cell_seconds"] = round(time.perf_counter() - start, 4)
            record["time_limit"] = time_limit
            atomic_write_text(stage / RECORD, json_text(record, sort_keys=False))
    except (OSError, DataError):  # another attempt at this cell finished first: its folder stands
        first = read_record(folder)
        if first is None:
            raise
        return first
    return record


def _watch_parent(parent: int) -> None:
    """End this process when ``parent`` is gone (a killed worker must not leave its cell running)."""
    while True:
        if os.getppid() != parent:
            os._exit(3)
        time.sleep(0.5)


def _child_main(argv: list[str]) -> int:
    stage, reference, parent = Path(argv[0]), Path(argv[1]), int(argv[2])
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    cell = Cell(**json.loads(sys.stdin.read()))
    atomic_write_text(stage / RECORD, json_text(_run_here(cell, stage, reference), sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
