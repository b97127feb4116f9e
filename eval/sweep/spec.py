"""A sweep spec file read and checked: the axes, the job kind and the configuration every cell shares.

``read_spec`` turns the TOML file (format: ``eval.sweep``'s docstring) into a ``SweepSpec``;
anything wrong is a ``DataError`` whose one line names the file and the key. The values of the
axes are checked against the run configuration later, cell by cell (``eval.sweep.cells``).
``with_changes`` and ``write_spec`` let a script derive a spec from another (the benchmark
scripts map their flags onto ``scripts/sweeps/*.toml`` so): the file written is the spec run.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from loopgraph.eval.config_io import dumps_toml, read_toml
from loopgraph.frontend.atomic import atomic_write_text
from loopgraph.frontend.errors import DataError

__all__ = [
    "JOB_KINDS",
    "SWEEP_KEYS",
    "DatasetEntry",
    "SweepSpec",
    "read_spec",
    "spec_from_mapping",
    "with_changes",
    "write_spec",
]

JOB_KINDS = ("process", "detect", "optimize")
SWEEP_KEYS = ("kind", "datasets", "methods", "seeds", "grid", "time_limit", "report")
# tables a cell's dotted keys may name, per job kind
TABLES = {
    "process": ("dataset", "method", "filter", "backend", "outputs", "detect"),
    "detect": ("dataset", "method", "filter", "backend", "outputs", "detect"),
    "optimize": ("backend", "outliers"),
}
# dotted keys that are axes of their own in [sweep]
AXIS_KEYS = {"dataset.source": "datasets", "method.name": "methods", "backend.robust": "methods"}
REPORTS = ("robust", "loops")


@dataclass(frozen=True)
class DatasetEntry:
    """One value of the datasets axis.

    Attributes
    ----------
    name : str
        What ``results.csv`` shows in the ``dataset`` column.
    source : str
        ``"synthetic"``, a dataset path (``{data}`` = the data root, relative paths from the spec's
        folder) or, for ``optimize``, a benchmark graph name or a pose-graph file.
    settings : tuple of (str, value)
        Dotted run-configuration keys this dataset also sets (e.g. ``detect.tolerance``).
    """

    name: str
    source: str
    settings: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec.

    Attributes
    ----------
    path : Path
        The spec file (named in every error).
    kind : str
        One of ``JOB_KINDS``.
    datasets : tuple of DatasetEntry
    methods : tuple of str or None
        Loop-closure methods (``process``, ``detect``) or robust options (``optimize``); ``(None,)``
        when the spec has no ``methods``: the shared configuration's.
    seeds : tuple of int or None
        Dataset seeds (``optimize``: the wrong loops' seed); None: no seed axis.
    grid : tuple of (str, tuple)
        Dotted run-configuration key -> the values it takes, in the file's order.
    shared : dict
        The file's other tables: the run configuration every cell starts from.
    time_limit : float or None
        Seconds a cell may run [s]; None: no limit.
    report : str or None
        A benchmark's own tables to write as well (``REPORTS``).
    """

    path: Path
    kind: str
    datasets: tuple[DatasetEntry, ...]
    methods: tuple[str | None, ...]
    seeds: tuple[int, ...] | None
    grid: tuple[tuple[str, tuple], ...]
    shared: dict[str, Any]
    time_limit: float | None = None
    report: str | None = None


def read_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec file; ``DataError`` naming the file and the key if it is wrong."""
    path = Path(path)
    return spec_from_mapping(read_toml(path), path)


def _list(sweep: Mapping, key: str, path: Path, default: Any) -> list:
    value = sweep.get(key, default)
    if not isinstance(value, list) or not value:
        raise DataError(path, f"sweep.{key} must be a non-empty list, got {value!r}")
    return value


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_dotted_key(key: str, kind: str, where: str, path: Path) -> None:
    """``DataError`` unless ``key`` is ``table.field`` with a table the job kind reads."""
    table, _, name = key.partition(".")
    if not name:
        raise DataError(path, f'{where}: key {key!r} must be dotted, table.key (e.g. "backend.robust")')
    if table not in TABLES[kind]:
        raise DataError(
            path,
            f"{where}: key {key!r}: a {kind} sweep reads tables {', '.join(TABLES[kind])}, not [{table}]",
        )
    if key in AXIS_KEYS and not (kind != "optimize" and key == "backend.robust"):
        raise DataError(path, f"{where}: key {key!r} is an axis of its own: use sweep.{AXIS_KEYS[key]}")


def _dataset(entry: Any, kind: str, index: int, path: Path) -> DatasetEntry:
    where = f"sweep.datasets[{index}]"
    if isinstance(entry, str):
        return DatasetEntry(entry, entry)
    if not isinstance(entry, Mapping) or not isinstance(entry.get("source"), str):
        raise DataError(path, f"{where} must be a string or a table with a source string, got {entry!r}")
    settings = {k: v for k, v in entry.items() if k not in ("name", "source")}
    for key in settings:
        check_dotted_key(key, kind, where, path)
    name = entry.get("name", entry["source"])
    if not isinstance(name, str):
        raise DataError(path, f"{where}.name must be a string, got {name!r}")
    return DatasetEntry(name, entry["source"], tuple(settings.items()))


def spec_from_mapping(data: Mapping[str, Any], path: Path) -> SweepSpec:
    """The ``SweepSpec`` of a parsed spec file ``path`` (the tables ``read_toml`` returns)."""
    data = dict(data)
    sweep = data.pop("sweep", None)
    if not isinstance(sweep, Mapping):
        raise DataError(path, "no [sweep] table (it names the job kind and the axes)")
    unknown = sorted(set(sweep) - set(SWEEP_KEYS))
    if unknown:
        raise DataError(
            path,
            f"unknown key(s) {', '.join('sweep.' + k for k in unknown)}; allowed: {', '.join(SWEEP_KEYS)}",
        )
    kind = sweep.get("kind", "process")
    if kind not in JOB_KINDS:
        raise DataError(path, f"sweep.kind must be one of {', '.join(JOB_KINDS)}, got {kind!r}")
    for table in data:
        if table == "seed" and kind == "optimize":
            raise DataError(path, "seed: an optimize sweep takes its wrong loops' seeds from sweep.seeds")
        if table != "seed" and table not in TABLES[kind]:
            raise DataError(path, f"unknown table [{table}]; a {kind} sweep reads {', '.join(TABLES[kind])}")
        if table != "seed" and not isinstance(data[table], Mapping):
            raise DataError(path, f"{table} must be a table ([{table}]), got {data[table]!r}")
    default_source = data.get("dataset", {}).get("source", "synthetic") if kind != "optimize" else None
    entries = _list(sweep, "datasets", path, [default_source] if default_source else None)
    datasets = tuple(_dataset(e, kind, i, path) for i, e in enumerate(entries))
    names = [d.name for d in datasets]
    if len(set(names)) != len(names):
        raise DataError(path, f"sweep.datasets: names repeat ({', '.join(names)}); give each a name")
    methods = _list(sweep, "methods", path, [None])
    if not all(m is None or isinstance(m, str) for m in methods):
        raise DataError(path, f"sweep.methods must be a list of names, got {methods!r}")
    seeds = None
    if "seeds" in sweep:
        seeds = _list(sweep, "seeds", path, None)
        if not all(_integer(s) for s in seeds):
            raise DataError(path, f"sweep.seeds must be a list of integers, got {seeds!r}")
    grid = sweep.get("grid", {})
    if not isinstance(grid, Mapping):
        raise DataError(path, f"sweep.grid must be a table ([sweep.grid]), got {grid!r}")
    for key, values in grid.items():
        check_dotted_key(key, kind, "sweep.grid", path)
        if not isinstance(values, list) or not values:
            raise DataError(path, f"sweep.grid: {key!r} must be a non-empty list of values, got {values!r}")
    limit = sweep.get("time_limit")
    if limit is not None and (
        isinstance(limit, bool)
        or not isinstance(limit, int | float)
        or not math.isfinite(limit)
        or limit <= 0
    ):
        raise DataError(path, f"sweep.time_limit must be a positive number of seconds, got {limit!r}")
    report = sweep.get("report")
    if report is not None and report not in REPORTS:
        raise DataError(path, f"sweep.report must be one of {', '.join(REPORTS)}, got {report!r}")
    return SweepSpec(
        path=path,
        kind=kind,
        datasets=datasets,
        methods=tuple(methods),
        seeds=None if seeds is None else tuple(seeds),
        grid=tuple((k, tuple(v)) for k, v in grid.items()),
        shared=data,
        time_limit=None if limit is None else float(limit),
        report=report,
    )


def with_changes(tables: Mapping[str, Any], changes: Mapping[tuple[str, ...], Any]) -> dict[str, Any]:
    """A copy of a spec's tables with values set: ``("sweep", "grid", "outliers.count") -> [0, 10]``.

    Each key is the path of tables down to the value (missing tables are made); a value of None
    leaves that key as it is.
    """
    result = copy.deepcopy(dict(tables))
    for path, value in changes.items():
        if value is None:
            continue
        table = result
        for name in path[:-1]:
            table = table.setdefault(name, {})
        table[path[-1]] = copy.deepcopy(value)
    return result


def write_spec(tables: Mapping[str, Any], path: str | Path, header: str = "") -> SweepSpec:
    """Write ``tables`` as a spec file (atomically) and read it back: the spec that file holds.

    ``header`` lines become comments at the top.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, dumps_toml(tables, header=header))
    return read_spec(path)
