"""A sweep's cells: the cartesian product of its axes, each an effective configuration with an identity.

A ``Cell`` holds the values of the axes it was made from (what ``results.csv`` shows) and its
``job``: the plain, JSON-able configuration the job kind runs (``eval.sweep.jobs``). For
``process`` and ``detect`` that is the run configuration's tables after every default is filled
in (``run_config.as_tables``), so that two spellings of one configuration are one cell.

A cell's identity (``Cell.id``) is a hash of its kind, its job and the code version
(``code_version``: the package version and a hash of every ``.py`` source of the package): a
cell done before is recognised only when neither its effective configuration nor the code has
changed. Cells with the same identity are one cell (an outlier-free ``optimize`` cell does not
depend on the seed, so it is run once, under the first seed).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import importlib
import itertools
import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from loopgraph.eval.sweep.spec import DatasetEntry, SweepSpec
from loopgraph.frontend.errors import DataError

__all__ = ["Cell", "expand_cells", "code_version", "cell_id", "resolve_source", "OUTLIER_DEFAULTS"]

OUTLIER_DEFAULTS = {"kind": "random", "count": 0}
"""``[outliers]`` of an ``optimize`` sweep: kind (``wrong_loops.OUTLIER_KINDS``), wrong loops added."""
PACKAGES = ("loopgraph", "loopgraph.frontend", "loopgraph.backend", "loopgraph.eval")


@dataclass(frozen=True)
class Cell:
    """One cell of a sweep.

    Attributes
    ----------
    id : str
        16 hex digits: hash of ``kind``, ``job`` and the code version (``cell_id``).
    name : str
        Its folder under ``OUT/cells``: the axes' values, then the id.
    kind : str
        Job kind (``spec.JOB_KINDS``).
    axes : dict
        Column -> value: ``dataset`` (the entry's name), ``method``, the grid's dotted keys,
        ``seed``; the method and seed only when the spec sweeps them.
    job : dict
        What the job runs (plain JSON values).
    """

    id: str
    name: str
    kind: str
    axes: dict[str, Any]
    job: dict[str, Any]


@lru_cache(maxsize=1)
def code_version() -> str:
    """``VERSION+HASH``: the package version and 12 hex digits of a hash of its ``.py`` sources.

    Sources are keyed by module name, so an editable and a wheel install of the same code agree.
    """
    from loopgraph import __version__

    digests: dict[str, str] = {}
    for package in PACKAGES:
        root = Path(importlib.import_module(package).__file__).parent
        for path in root.rglob("*.py"):
            module = ".".join((package, *path.relative_to(root).with_suffix("").parts))
            digests.setdefault(module, hashlib.sha256(path.read_bytes()).hexdigest())
    total = hashlib.sha256(json.dumps(sorted(digests.items())).encode()).hexdigest()
    return f"{__version__}+{total[:12]}"


def cell_id(kind: str, job: dict[str, Any], code: str) -> str:
    """16 hex digits identifying a cell: its kind, effective configuration and the code version."""
    text = json.dumps({"kind": kind, "job": job, "code": code}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def resolve_source(source: str, spec_path: Path) -> str:
    """A dataset source as a cell runs it: ``{data}`` -> the data root; relative to the spec's folder."""
    if source == "synthetic":
        return source
    if "{data}" in source:
        from loopgraph.frontend.datasets.data_root import data_root

        source = source.replace("{data}", str(data_root()))
    path = Path(source).expanduser()
    return str(path if path.is_absolute() else (spec_path.parent / path).resolve())


def _set(tables: dict[str, Any], key: str, value: Any) -> None:
    table, _, name = key.partition(".")
    tables.setdefault(table, {})[name] = value


def _run_job(spec: SweepSpec, dataset: DatasetEntry, method: str | None, settings: dict, seed: int | None):
    """``{"config": tables}`` of a ``process`` / ``detect`` cell."""
    from loopgraph.eval.run_config import as_tables, run_config_from_mapping

    tables = copy.deepcopy(spec.shared)
    if seed is not None:
        tables["seed"] = seed
    _set(tables, "dataset.source", resolve_source(dataset.source, spec.path))
    if method is not None:
        _set(tables, "method.name", method)
    for key, value in settings.items():
        _set(tables, key, value)
    if "backend.robust" in settings and "backend.rejection" not in settings:
        tables["backend"]["rejection"] = "none"  # as --robust: the spelling names the pair as a whole
    return {"config": as_tables(run_config_from_mapping(tables))}


def _graph_source(source: str, spec_path: Path) -> dict[str, str]:
    from loopgraph.backend.graph_datasets import BENCHMARK_GRAPHS, WHEEL_GRAPHS
    from loopgraph.frontend.datasets.data_root import data_root

    if source in WHEEL_GRAPHS:
        return {"name": source, "wheel": source}
    if source in BENCHMARK_GRAPHS:  # Vertigo's, read with or without their vertices
        return {"name": source, "root": str(data_root() / "posegraphs")}
    path = Path(resolve_source(source, spec_path))
    if not path.is_file():
        raise ValueError(
            f"graph {source!r} is neither a benchmark graph ({', '.join(BENCHMARK_GRAPHS)}) nor a file"
        )
    return {"name": path.stem, "path": str(path)}


def _optimize_job(
    spec: SweepSpec, dataset: DatasetEntry, method: str | None, settings: dict, seed: int | None
):
    """``{"graph", "backend", "outliers"}`` of an ``optimize`` cell (wrong loops added to a graph)."""
    from loopgraph.backend.config import BackendConfig
    from loopgraph.eval.benchmarking.wrong_loops import OUTLIER_KINDS
    from loopgraph.frontend.config import as_plain, config_from_mapping

    tables = copy.deepcopy(spec.shared)
    for key, value in settings.items():
        _set(tables, key, value)
    backend = config_from_mapping(BackendConfig, tables.get("backend", {}), "backend")
    if method is not None:
        backend = dataclasses.replace(backend, robust=method, rejection="none")
    outliers = {**OUTLIER_DEFAULTS, **tables.get("outliers", {})}
    unknown = sorted(set(outliers) - set(OUTLIER_DEFAULTS))
    if unknown:
        raise ValueError(
            f"unknown key(s) {', '.join('outliers.' + k for k in unknown)}; allowed: kind, count"
        )
    if outliers["kind"] not in OUTLIER_KINDS:
        raise ValueError(f"outliers.kind must be one of {', '.join(OUTLIER_KINDS)}, got {outliers['kind']!r}")
    count = outliers["count"]
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"outliers.count must be an integer >= 0, got {count!r}")
    # without wrong loops the seed draws nothing: one cell, whatever the seed
    outliers["seed"] = 0 if seed is None or count == 0 else seed
    return {
        "graph": _graph_source(dataset.source, spec.path),
        "backend": as_plain(backend),
        "outliers": outliers,
    }


def _folder_name(axes: dict[str, Any], identity: str) -> str:
    words = "-".join(str(v) for v in axes.values() if v is not None)
    words = re.sub(r"[^A-Za-z0-9.=+_-]+", "_", words)[:80]
    return f"{words}-{identity}"


def expand_cells(spec: SweepSpec, code: str | None = None) -> list[Cell]:
    """Every cell of ``spec``: datasets x methods x grid values x seeds, in that order.

    Parameters
    ----------
    spec : SweepSpec
    code : str, optional
        Code version in the identities; default ``code_version()``.

    Raises
    ------
    DataError
        A cell whose configuration is not valid, naming the spec file, the cell and the key.
    """
    code = code if code is not None else code_version()
    keys = [k for k, _ in spec.grid]
    make_job = _optimize_job if spec.kind == "optimize" else _run_job
    cells: dict[str, Cell] = {}
    for dataset, method, values, seed in itertools.product(
        spec.datasets, spec.methods, itertools.product(*(v for _, v in spec.grid)), spec.seeds or (None,)
    ):
        axes: dict[str, Any] = {"dataset": dataset.name}
        if method is not None:
            axes["method"] = method
        axes.update(zip(keys, values, strict=True))
        if seed is not None:
            axes["seed"] = seed
        settings = {**dict(dataset.settings), **dict(zip(keys, values, strict=True))}
        try:
            job = make_job(spec, dataset, method, settings, seed)
        except (ValueError, TypeError) as exc:  # ConfigError and the dataclasses' own checks
            label = ", ".join(f"{k} = {v!r}" for k, v in axes.items())
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise DataError(spec.path, f"cell ({label}): {message}") from None
        identity = cell_id(spec.kind, job, code)
        cells.setdefault(identity, Cell(identity, _folder_name(axes, identity), spec.kind, axes, job))
    return list(cells.values())
