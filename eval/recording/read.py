"""Reading a recording back: which entities it holds, and the rows and values of one component."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow.compute as pc
from rerun.chunk import RrdReader

from loopgraph.frontend.errors import DataError


def _reader(path: str | Path) -> RrdReader:
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "recording not found")
    try:
        return RrdReader(path)
    except (RuntimeError, ValueError) as exc:
        raise DataError(path, f"cannot read recording: {exc}") from None


def _chunks(path: str | Path):
    """The chunks of the file's first recording store (not its blueprint)."""
    try:
        yield from _reader(path).stream()
    except (RuntimeError, ValueError) as exc:
        raise DataError(path, f"cannot read recording: {exc}") from None


def _user_entity(entity_path: str) -> str | None:
    """``world/x`` for ``/world/x``; None for rerun's own entities (``/__properties`` ...)."""
    name = entity_path.lstrip("/")
    return None if name.startswith("__") else name


def read_recording_summary(path: str | Path) -> dict[str, Any]:
    """Which entities an ``.rrd`` file's recording holds, and how many rows (log calls) each.

    Parameters
    ----------
    path : path-like
        An ``.rrd`` file.

    Returns
    -------
    dict
        ``"entities"``: set of entity paths without the leading slash (``"camera/panorama"``);
        ``"counts"``: dict entity path → number of rows. Rerun's own entities
        (``__properties``) are left out.
    """
    counts: dict[str, int] = {}
    for chunk in _chunks(path):
        name = _user_entity(chunk.entity_path)
        if name is not None:
            counts[name] = counts.get(name, 0) + chunk.num_rows
    return {"entities": set(counts), "counts": counts}


def read_recording_instances(path: str | Path, entity_path: str, component: str) -> list[int]:
    """Number of instances (strips, points, nodes ...) in each row of one entity, in log order.

    Parameters
    ----------
    path : path-like
        An ``.rrd`` file.
    entity_path : str
        E.g. ``"world/loops/accepted"``.
    component : str
        Column name ``Archetype:field``, e.g. ``"LineStrips2D:strips"``.

    Returns
    -------
    list of int
        One count per row that holds the component, ordered by rerun row id (log order).
    """
    return _component_rows(
        path, entity_path, component, lambda column: pc.fill_null(pc.list_value_length(column), 0).to_pylist()
    )


def read_recording_values(path: str | Path, entity_path: str, component: str) -> list[Any]:
    """The values of one component of one entity, one Python list per row, in log order.

    Parameters
    ----------
    path : path-like
        An ``.rrd`` file.
    entity_path : str
        E.g. ``"world/topology"``.
    component : str
        Column name ``Archetype:field``, e.g. ``"GraphNodes:positions"``.

    Returns
    -------
    list
        Per row, the component's instances as Python values (``[x, y]`` pairs, strings ...).
    """
    return _component_rows(path, entity_path, component, lambda column: column.to_pylist())


def _component_rows(path: str | Path, entity_path: str, component: str, per_row) -> list[Any]:
    """``per_row(column)`` of one component of one entity, the rows of all chunks in log order."""
    rows: list[tuple[bytes, Any]] = []
    for chunk in _chunks(path):
        if _user_entity(chunk.entity_path) != entity_path.lstrip("/"):
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        ids = batch.column("rerun.controls.RowId").to_pylist()
        rows.extend(zip(ids, per_row(batch.column(component)), strict=True))
    # Row ids are time-ordered UIDs whose bytes sort chronologically.
    return [value for _, value in sorted(rows, key=lambda row: row[0])]


def read_recording_stores(path: str | Path) -> list[tuple[str, str]]:
    """``(kind, application_id)`` of every store in the file: ``"recording"`` and ``"blueprint"``."""
    reader = _reader(path)
    try:
        stores = [*reader.recordings(), *reader.blueprints()]
    except (RuntimeError, ValueError) as exc:
        raise DataError(path, f"cannot read recording: {exc}") from None
    return [(s.kind, s.application_id) for s in stores]
